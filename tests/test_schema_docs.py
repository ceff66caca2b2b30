"""docs/scenarios.md is the generated reference of every scenario field (``grainpress schema``):
it is up to date, it has a section for every kind and a row for every field of every table,
and an unknown kind is one clear error line."""

import re
import typing
from pathlib import Path
from typing import Annotated, Literal

import pytest
from pydantic import BaseModel

from grainpress import cli
from grainpress.scenario import KINDS, SCHEMA_COMMAND, model_class, schema_reference

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"


def _models(ann) -> list[type[BaseModel]]:
    """Every model class inside an annotation (tables, optional tables, arrays, unions)."""
    while typing.get_origin(ann) is Annotated:
        ann = typing.get_args(ann)[0]
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return [ann]
    if typing.get_origin(ann) is Literal:
        return []
    return [m for a in typing.get_args(ann) for m in _models(a)]


def _tables(cls: type[BaseModel], path: str = "") -> list[tuple[str, type[BaseModel]]]:
    """``(dotted path, model)`` of the table and of every table below it."""
    out = [(path, cls)]
    for name, field in cls.model_fields.items():
        for m in _models(field.annotation):
            out += _tables(m, f"{path}.{name}" if path else name)
    return out


def _sections(text: str) -> dict[str, str]:
    parts = re.split(r"^## kind = (\S+)$", text, flags=re.M)
    return dict(zip(parts[1::2], parts[2::2]))


def test_docs_are_up_to_date():
    assert DOC.is_file(), f"docs/scenarios.md is missing; generate it with: {SCHEMA_COMMAND}"
    assert DOC.read_text(encoding="utf-8") == schema_reference(), \
        f"docs/scenarios.md is stale (a scenario model changed); regenerate it with: {SCHEMA_COMMAND}"


def test_generated_and_deterministic():
    text = schema_reference()
    assert text == schema_reference()
    assert "Generated" in text.splitlines()[2] and SCHEMA_COMMAND in text.splitlines()[2]
    assert not re.search(r"0x[0-9a-f]{6,}|/work/|/home/|/tmp/", text)


def test_every_kind_and_every_field_appears():
    sections = _sections(schema_reference())
    assert sorted(sections) == sorted(KINDS)
    for kind in KINDS:
        section = sections[kind]
        headings = re.split(r"^### ", section, flags=re.M)
        for path, model in _tables(model_class(kind)):
            title = f"`[{path}]`" if path else "top level"
            alt = f"`[[{path}]]`"
            blocks = [h for h in headings if h.startswith((title + "\n", alt + "\n", alt + " with "))]
            assert blocks, f"{kind}: no table for {path or 'the top level'}"
            tag = model.model_fields.get("type")
            if tag is not None and typing.get_origin(tag.annotation) is Literal and len(blocks) > 1:
                blocks = [b for b in blocks if f'type = "{typing.get_args(tag.annotation)[0]}"' in b.split("\n")[0]]
                assert blocks, f"{kind}: no table for the {model.__name__} alternative of {path}"
            for name in model.model_fields:
                assert any(f"\n| `{name}` |" in b for b in blocks), f"{kind}: {path}.{name} missing"


def test_one_kind():
    text = schema_reference("lab")
    assert list(_sections(text)) == ["lab"]
    assert '`[[stages]]` with type = "triaxial"' in text


@pytest.mark.parametrize("args", [["schema"], ["schema", "dem"]])
def test_cli_prints_the_reference(capsys, args):
    assert cli.main(args) == 0
    assert capsys.readouterr().out == schema_reference(*args[1:])


def test_unknown_kind_is_one_line_and_exit_2(capsys):
    assert cli.main(["schema", "nosuchkind"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "nosuchkind" in err and all(k in err for k in KINDS)
