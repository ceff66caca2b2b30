"""Names and paths in scenario and campaign files: what a file may name, where it may write,
and the checks of the files it reads.

Names (``run.name``, ``campaign.name``, ...) become directory names (``runs/<run.name>``),
so :func:`check_name` refuses path separators, ``..`` and control characters.

Paths that a scenario **writes** (a ``save`` stage's ``file``, ``specimen.export``) are,
in scenario and campaign files, relative paths without ``..``: the run writes them under
its *write root*, the run directory, or the directory named with ``--write-root`` on the
command line (``grainpress run FILE --write-root .`` writes them relative to the current
directory, as the coke workflow expects).  :func:`output_path` resolves a written path
at the moment it is written and refuses one that leaves the root (through a symbolic link,
say).  From Python (a scenario dict) a written path may also be absolute, and without an
active write root (an engine built and stepped by hand) a relative one is relative to the
working directory, as before.  Inside :func:`no_writes` (what :func:`grainpress.simulate`
sets, which runs a scenario in memory) every written path is refused, at the scenario's
build, with a ScenarioError naming the field.

Paths that a scenario **reads** (packings, state files) may point anywhere the user can
read; :func:`read_xyzr_checked` and :func:`check_state_file` check existence and format
before use, and name the file and the line (or the missing array) when something is
wrong.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import os
import unicodedata
import zipfile
from collections.abc import Iterator
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from .errors import GrainpressError, ScenarioError

_WRITE_ROOT: contextvars.ContextVar[Path | None] = contextvars.ContextVar("grainpress_write_root", default=None)
_NO_WRITES: contextvars.ContextVar[str | None] = contextvars.ContextVar("grainpress_no_writes", default=None)
_BIDI = set(range(0x202A, 0x202F)) | set(range(0x2066, 0x206A))


def control_character(text: str) -> tuple[int, str] | None:
    """``(position, character)`` of the first control character of ``text`` (ASCII and
    C1 controls, NUL, line and paragraph separators, bidirectional overrides), or None."""
    for i, ch in enumerate(text):
        if unicodedata.category(ch) in ("Cc", "Zl", "Zp") or ord(ch) in _BIDI:
            return i, ch
    return None


def name_problem(value: str) -> str | None:
    """Why ``value`` cannot be a name that becomes a directory name, or None."""
    bad = control_character(value)
    if bad is not None:
        return f"must not contain control characters (found {bad[1]!r} at position {bad[0]})"
    if "/" in value or "\\" in value:
        return "must be a plain name without path separators '/' or '\\'"
    if ".." in value:
        return "must not contain '..'"
    if value.strip() != value or not value.strip(". "):
        return "must not start or end with spaces, nor be only dots"
    return None


def written_path_problem(value: str) -> str | None:
    """Why ``value`` cannot be a path written by a scenario file, or None."""
    bad = control_character(value)
    if bad is not None:
        return f"must not contain control characters (found {bad[1]!r} at position {bad[0]})"
    if value.startswith(("/", "\\", "~")) or os.path.isabs(value) or (len(value) > 1 and value[1] == ":"):
        return ("must be a relative path: a scenario file writes under the run directory (or under the "
                "directory given with --write-root)")
    parts = PurePosixPath(value.replace("\\", "/")).parts
    if ".." in parts:
        return "must not contain '..': a scenario file writes under the run directory (or --write-root)"
    if value.endswith(("/", "\\")) or not parts or parts[-1] in (".",):
        return "must name a file, not a directory"
    return None


# ------------------------------------------------------------------ write root
@contextlib.contextmanager
def write_root(path: str | Path | None) -> Iterator[Path | None]:
    """Within the block, relative written paths resolve under ``path`` (None: no root,
    paths as given)."""
    token = _WRITE_ROOT.set(None if path is None else Path(path))
    try:
        yield _WRITE_ROOT.get()
    finally:
        _WRITE_ROOT.reset(token)


@contextlib.contextmanager
def no_writes(reason: str) -> Iterator[None]:
    """Within the block, :func:`output_path` refuses every written path (check_only too,
    so a scenario's build refuses it before any step), saying ``reason``."""
    token = _NO_WRITES.set(reason)
    try:
        yield
    finally:
        _NO_WRITES.reset(token)


def active_write_root() -> Path | None:
    """The write root set by :func:`write_root`, or None."""
    return _WRITE_ROOT.get()


def _inside(path: Path, root: Path) -> bool:
    real_root = os.path.realpath(root)
    real = os.path.realpath(path)
    try:
        return os.path.commonpath([real_root, real]) == real_root
    except ValueError:  # different drives
        return False


def output_path(field: str, value: str | Path, check_only: bool = False) -> Path:
    """Where a written path of a scenario goes: under the active write root (refused,
    naming ``field``, when it would leave it), else as given; refused inside
    :func:`no_writes`.  Creates the parent directories unless ``check_only``."""
    text = str(value)
    bad = control_character(text)
    if bad is not None:
        raise ScenarioError(f"{field}: must not contain control characters (found {bad[1]!r} at position {bad[0]})")
    refused = _NO_WRITES.get()
    if refused is not None:
        raise ScenarioError(f"{field}: {text!r} would be written, but {refused}")
    p = Path(text)
    root = _WRITE_ROOT.get()
    if root is not None:
        target = p if p.is_absolute() else root / p
        if not _inside(target, root):
            raise ScenarioError(f"{field}: {text!r} resolves to {os.path.realpath(target)}, outside the write root "
                                f"{root} (the run directory, or --write-root); give a relative path below it")
    else:
        target = p
    if not check_only:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ScenarioError(f"{field}: cannot create the directory of {str(target)!r} "
                                f"({exc.strerror or exc})") from None
    return target


# ------------------------------------------------------------------ read files
def check_input_file(field: str | None, value: str | Path, what: str = "file",
                     error: type[GrainpressError] = ScenarioError) -> Path:
    """``value`` as a Path, refused (an ``error`` naming ``field`` when given) unless it is a
    readable file."""
    where = f"{field}: " if field else ""
    p = Path(value)
    if not p.exists():
        raise error(f"{where}{what} {str(p)!r} does not exist")
    if not p.is_file():
        raise error(f"{where}{str(p)!r} is not a file")
    if not os.access(p, os.R_OK):
        raise error(f"{where}{str(p)!r} is not readable (permissions)")
    return p


def xyzr_rows_estimate(path: Path) -> int:
    """Upper bound of the particle rows of an ``x y z r`` file from its size (each row
    has at least 8 bytes: four 1-digit numbers and separators)."""
    return path.stat().st_size // 8 + 1


def read_xyzr_checked(field: str | None, value: str | Path, max_rows: int | None = None,
                      error: type[GrainpressError] = ScenarioError) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (N, 3), radii (N,))`` of an ``x y z r`` text file (``#`` comments,
    whitespace or commas between numbers).  The one reader of the format (also behind
    :func:`grainpress.io.text.read_xyzr`): every problem (missing or unreadable file, not
    UTF-8 text, a row without exactly 4 numbers, a non-finite value, a radius <= 0, no rows
    at all, more than ``max_rows`` rows) is an ``error`` naming ``field`` (when given), the
    file and the line."""
    where = f"{field}: " if field else ""
    p = check_input_file(field, value, "packing file", error)
    rows: list[list[float]] = []
    try:
        fh = open(p, "rb")
    except OSError as exc:
        raise error(f"{where}{str(p)!r} cannot be read ({exc.strerror or exc})") from None
    with fh:
        for number, raw in enumerate(fh, start=1):
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError:
                raise error(f"{where}{p} line {number}: not text (an 'x y z r' file is UTF-8 text with "
                            f"4 numbers x y z r per line)") from None
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            fields = text.replace(",", " ").split()
            shown = text if len(text) <= 60 else text[:57] + "..."
            if len(fields) != 4:
                raise error(f"{where}{p} line {number}: expected 4 numbers x y z r, got {len(fields)} "
                            f"field(s): {shown!r}")
            try:
                values = [float(f) for f in fields]
            except ValueError:
                raise error(f"{where}{p} line {number}: expected 4 numbers x y z r, not {shown!r}") from None
            if not all(math.isfinite(v) for v in values) or values[3] <= 0:
                raise error(f"{where}{p} line {number}: x y z must be finite and r finite and > 0 [m] "
                            f"(got {shown!r})")
            rows.append(values)
            if max_rows is not None and len(rows) > max_rows:
                raise error(f"{where}{p} has more than {max_rows} particle rows")
    if not rows:
        raise error(f"{where}{p} holds no 'x y z r' rows (only comments or blank lines)")
    data = np.array(rows, dtype=np.float64).reshape(-1, 4)
    return np.ascontiguousarray(data[:, :3]), np.ascontiguousarray(data[:, 3])


def check_state_file(field: str, value: str | Path, required: tuple[str, ...] = ()) -> Path:
    """Refuse (naming ``field`` and the file) a state file that is not an ``.npz``
    archive of plain arrays holding ``required``; returns its Path."""
    p = check_input_file(field, value, "state file")
    if not zipfile.is_zipfile(p):
        raise ScenarioError(f"{field}: {str(p)!r} is not an .npz archive (not a zip file); give a state written "
                            f"by a stage type = 'save'")
    try:
        with zipfile.ZipFile(p) as z:
            names = {n[:-4] if n.endswith(".npy") else n for n in z.namelist()}
    except (OSError, zipfile.BadZipFile) as exc:
        raise ScenarioError(f"{field}: {str(p)!r} cannot be read as an .npz archive ({exc})") from None
    missing = [k for k in required if k not in names]
    if missing:
        raise ScenarioError(f"{field}: {str(p)!r} lacks the arrays {', '.join(missing)}: it was not written by a "
                            f"stage type = 'save'")
    return p


def load_npz(field: str, path: Path) -> dict[str, Any]:
    """The arrays of an ``.npz`` archive (0-d arrays as scalars), without pickles;
    ScenarioError naming ``field`` and the file when it cannot be read."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: (z[k].item() if z[k].ndim == 0 else z[k].copy()) for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise ScenarioError(f"{field}: {str(path)!r} cannot be read as an .npz state ({exc})") from None
