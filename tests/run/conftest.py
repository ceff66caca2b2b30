"""Fixtures of the run-machinery tests (helpers live in run_helpers.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))


@pytest.fixture
def toy_kind(monkeypatch):
    """Register the toy engine as kind "toy" for the duration of a test."""
    from grainpress import scenario

    monkeypatch.setitem(scenario.KINDS, "toy", "toy_engine:ToyScenario")
    return "toy"

