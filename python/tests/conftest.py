"""Shared fixtures: the trainer binary the bit-equality tests run."""

import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def trainer_bin():
    """The trainer binary: $SWARMNAV_TRAINER, or the workspace's target/release/trainer.
    Missing is a failure, not a skip: these tests are the point of the package."""
    path = pathlib.Path(os.environ.get("SWARMNAV_TRAINER", REPO / "target" / "release" / "trainer"))
    if not path.is_file():
        pytest.fail(f"no trainer binary at {path}: run `cargo build --release -p trainer` "
                    "or set SWARMNAV_TRAINER")
    return path


def run(cmd, **kw):
    """Runs a command, failing the test with its stderr when it fails."""
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if p.returncode != 0:
        pytest.fail(f"{' '.join(map(str, cmd))} exited {p.returncode}:\n{p.stderr}")
    return p.stdout
