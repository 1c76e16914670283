"""Shared test fixtures.

Real data comes from the read-only shared folder: ``$LLA_SHARED_ROOT`` (default ``../shared``
next to the repository). Tests that need it skip with a clear message when it is absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# MuJoCo picks its GL backend at first import: software EGL for off-screen rendering.
os.environ.setdefault("MUJOCO_GL", "egl")

REPO_ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"


def shared_root() -> Path:
    return Path(os.environ.get("LLA_SHARED_ROOT", REPO_ROOT.parent / "shared")).resolve()


@pytest.fixture(scope="session")
def shared() -> Path:
    """The shared data folder (menagerie/, mocap/, paper/)."""
    root = shared_root()
    if not (root / "mocap").is_dir():
        pytest.skip(f"shared data not found at {root} (set LLA_SHARED_ROOT)")
    return root


@pytest.fixture(scope="session")
def mocap(shared: Path) -> Path:
    return shared / "mocap"


@pytest.fixture(scope="session")
def menagerie_root(shared: Path) -> Path:
    root = shared / "menagerie"
    os.environ.setdefault("MENAGERIE_ROOT", str(root))
    return root
