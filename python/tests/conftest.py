"""Shared fixtures: the repository's scenarios and the CLI binary built from
the same sources (the equivalence tests compare its files with the package's)."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="session")
def scenarios() -> pathlib.Path:
    """The shipped scenarios directory."""
    return SCENARIOS


@pytest.fixture(scope="session")
def cli() -> str:
    """Path of the `skinswarm` binary: $SKINSWARM_BIN, else target/release/skinswarm."""
    path = os.environ.get("SKINSWARM_BIN") or str(ROOT / "target" / "release" / "skinswarm")
    if not os.path.exists(path):
        pytest.fail(f"the CLI binary {path} does not exist: run `cargo build --release` (scripts/test-all does)")
    return path


def run_cli(cli: str, *args: str) -> subprocess.CompletedProcess:
    """Runs the CLI with XDG_RUNTIME_DIR set, capturing its output."""
    env = dict(os.environ)
    env.setdefault("XDG_RUNTIME_DIR", "/tmp/skinswarm-xdg-runtime")
    return subprocess.run([cli, *args], capture_output=True, text=True, env=env, check=False)
