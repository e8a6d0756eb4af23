"""Shared helpers: the repository root and the `qsd` CLI the package is checked against."""

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def qsd_binary() -> Path:
    """The CLI built from the same tree (scripts/test.sh builds it first)."""
    path = Path(os.environ.get("QSD_BIN", ROOT / "target" / "debug" / "qsd"))
    if not path.exists():
        pytest.skip(f"no qsd binary at {path}: run `cargo build` (or set QSD_BIN)")
    return path


def run_qsd(*args: str, expect_rc: int = 0):
    """Runs the CLI; returns its stdout parsed as JSON."""
    out = subprocess.run([str(qsd_binary()), *args], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == expect_rc, out.stderr
    return json.loads(out.stdout)


@pytest.fixture
def root() -> Path:
    return ROOT
