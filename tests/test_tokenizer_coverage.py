"""``scripts/tokenizer_coverage.py``: nearest-training-pose distances with known answers."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "tokenizer_coverage.py"


def _module():
    spec = importlib.util.spec_from_file_location("tokenizer_coverage", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_nearest_distance_is_zero_in_the_bank_and_the_shift_outside() -> None:
    """A bank pose is at 0 mm; the same pose with every joint moved 3 cm is at 30 mm (the
    nearest bank pose is that one, the others lie farther)."""
    mod = _module()
    rng = np.random.default_rng(0)
    bank = rng.normal(size=(50, 21, 3))
    shift = np.zeros((1, 21, 3))
    shift[..., 2] = 0.03
    query = np.concatenate([bank[7:8], bank[3:4] + shift])
    d = mod.nearest_distance_mm(query, bank, chunk=1)
    np.testing.assert_allclose(d, [0.0, 30.0], atol=1e-9)


def test_ric_reads_the_root_relative_block() -> None:
    """The 21 joints of HumanML3D's ric block (columns 4..66) as (T, 21, 3)."""
    mod = _module()
    f = np.zeros((2, 263))
    f[:, 4:67] = np.arange(63)
    r = mod.ric(f)
    assert r.shape == (2, 21, 3) and r[1, 20, 2] == 62
