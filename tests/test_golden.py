"""The code reproduces the committed golden per-condition results exactly (tests/golden_results.py).

Captured before the restructuring of issue 10 (the commit is in tests/golden/README.md); every
later change that is meant to leave behaviour alone must keep these rows identical, to the
4 decimals of results.csv (0.1 um, 1e-4 deg): any change of physics, control, IK, scenario
streaming, the PPO path or the evaluation loop shows up here.
"""

from __future__ import annotations

import csv
import io

import pytest

from tests import golden_results as G


def _rows(text: str) -> list[dict]:
    return list(csv.DictReader(io.StringIO(text)))


def _assert_same(got_text: str, name: str):
    want = _rows((G.GOLDEN_DIR / name).read_text())
    got = _rows(got_text)
    assert len(got) == len(want) == G.N
    diffs = [(w["id"], k, w[k], g.get(k)) for w, g in zip(want, got) for k in w if g.get(k) != w[k]]
    assert not diffs, f"{len(diffs)} values differ from {name}; first: {diffs[:5]}"


@pytest.mark.slow
def test_nominal_reproduces_golden_results(tmp_path):
    _assert_same(G.nominal_csv(tmp_path), "nominal_controller_3mm_64.csv")


@pytest.mark.slow
def test_deterministic_tiny_residual_reproduces_golden_results(tmp_path):
    ckpt = G.tiny_residual_checkpoint(tmp_path)
    _assert_same(G.residual_csv(tmp_path, ckpt), "tiny_residual_controller_3mm_64.csv")
