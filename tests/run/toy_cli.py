"""``grainpress`` with the toy kind registered (for the subprocess tests)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from grainpress.scenario import KINDS  # noqa: E402

KINDS["toy"] = "toy_engine:ToyScenario"

if __name__ == "__main__":  # the guard matters: Dask's spawned workers import this file
    from grainpress.cli import main

    sys.exit(main(sys.argv[1:]))
