"""Paths the tests share: the repository, the `fulcrum` binary of the same build, and a
work folder (tests/tests/python.rs sets them; a run from a checkout falls back to the
repository and target/debug)."""

import os
import pathlib

import pytest

REPO = pathlib.Path(os.environ.get("FULCRUM_REPO", pathlib.Path(__file__).resolve().parents[2]))
BIN = pathlib.Path(os.environ.get("FULCRUM_BIN", REPO / "target" / "debug" / "fulcrum"))
SUTURE = REPO / "tasks" / "suture_slu.toml"
# The tests' fixture plugin that panics where its `panic_in` says (tests/fixtures/panicky).
PANICKY = os.environ.get("FULCRUM_PANICKY")


@pytest.fixture
def work(tmp_path):
    base = os.environ.get("FULCRUM_TEST_WORK")
    if base is None:
        return tmp_path
    d = pathlib.Path(base) / tmp_path.name
    d.mkdir(parents=True, exist_ok=True)
    return d
