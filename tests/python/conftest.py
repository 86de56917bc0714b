"""Fixtures of the surfront Python tests.

The module must import: a missing or broken module is a failure, never a skip (CTest sets PYTHONPATH to
the build's python/ folder). The real-data tests skip, with a message, without ../shared/data, as the
C++ tests do.
"""

import os
import pathlib
import shutil

import numpy as np
import pytest

import surfront  # noqa: F401  (an ImportError here fails the whole run)

REPO = pathlib.Path(__file__).resolve().parents[2]
DATA_DIR = pathlib.Path(os.environ.get("SURFRONT_DATA_DIR", REPO.parent / "shared" / "data"))
GEB079 = DATA_DIR / "maps" / "geb079.bt"


def cli_path():
    """The `surfront` command line: $SURFRONT_CLI (CTest sets it), else build*/bin/surfront."""
    env = os.environ.get("SURFRONT_CLI")
    if env:
        return env
    for b in ("build-py", "build"):
        p = REPO / b / "bin" / "surfront"
        if p.exists():
            return str(p)
    found = shutil.which("surfront")
    if found:
        return found
    pytest.fail("the surfront command line was not found: set SURFRONT_CLI")


@pytest.fixture(scope="session")
def cli():
    return cli_path()


@pytest.fixture(scope="session")
def geb079_path():
    if not GEB079.exists():
        pytest.skip(f"real data not found: {GEB079} (set SURFRONT_DATA_DIR)")
    return GEB079


@pytest.fixture(scope="session")
def geb079(geb079_path):
    return surfront.load_map(geb079_path)


def room_points(res=0.1):
    """A 3 x 3 x 2 m room open on its +x side: floor, three walls, a box, free inside (voxel centres)."""
    n = np.array([30, 30, 20])
    idx = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
    x, y, z = idx[:, 0], idx[:, 1], idx[:, 2]
    floor = z == 0
    walls = (x == 0) | (y == 0) | (y == n[1] - 1)
    box = (x >= 10) & (x < 14) & (y >= 12) & (y < 17) & (z >= 1) & (z < 6)
    occ = floor | walls | box
    free = ~occ & (x < n[0] - 1)
    centres = (idx + 0.5) * res
    return centres[occ], centres[free]


@pytest.fixture(scope="session")
def room():
    occ, free = room_points()
    return surfront.Map.from_points(occ, free, 0.1)
