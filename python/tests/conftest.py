"""Shared fixtures: the `fastslow` command-line tool the bindings are checked against.

The CLI is found through FASTSLOW_CLI (a path), else target/release/fastslow of the repository
(CARGO_TARGET_DIR honoured). Without it the CLI comparisons are skipped, unless
FASTSLOW_REQUIRE_CLI=1 (CI), where a missing CLI fails them.
"""

import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
DATA = REPO / "tests" / "data"


def _find_cli():
    if os.environ.get("FASTSLOW_CLI"):
        return pathlib.Path(os.environ["FASTSLOW_CLI"])
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    return target / "release" / "fastslow"


@pytest.fixture(scope="session")
def cli():
    """A function running the fastslow CLI with the given arguments; returns its stdout."""
    path = _find_cli()
    if not path.is_file():
        if os.environ.get("FASTSLOW_REQUIRE_CLI") == "1":
            pytest.fail(f"the fastslow CLI is not at {path} (set FASTSLOW_CLI)")
        pytest.skip(f"the fastslow CLI is not at {path} (set FASTSLOW_CLI)")

    def run(*args):
        r = subprocess.run(
            [str(path), *map(str, args)], capture_output=True, text=True, check=False
        )
        if r.returncode != 0:
            raise AssertionError(f"fastslow {' '.join(map(str, args))}: {r.stderr.strip()}")
        return r.stdout

    return run


@pytest.fixture(scope="session")
def data():
    """The repository's test data directory."""
    return DATA
