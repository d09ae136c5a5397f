import os
import shutil
import subprocess

import pytest


@pytest.fixture(scope="session")
def ferret_bin():
    """The `ferret` binary the CLI comparisons run (FERRET_BIN, else on PATH)."""
    path = os.environ.get("FERRET_BIN") or shutil.which("ferret")
    assert path and os.path.exists(path), "set FERRET_BIN to the ferret binary"
    return path


def sorted_lines(folder):
    with open(os.path.join(folder, "episodes.jsonl"), encoding="utf-8") as f:
        return sorted(line for line in f.read().splitlines() if line)


def run_cli(ferret_bin, *args):
    return subprocess.run([ferret_bin, *args], capture_output=True, text=True)
