"""The code reproduces the committed golden per-condition results exactly (tests/golden_results.py).

Every change that is meant to leave behaviour alone must keep these rows identical, to the 4 decimals of
results.csv (0.1 um, 1e-4 deg): any change of physics, control, IK, scenario streaming, the PPO path or the
evaluation loop shows up here. One set per physics model (the default stiff one and env=soft) and vector ISA
(tests/golden/PHYSICS/ISA, bookrl.numerics): a CPU of another ISA computes other, equally valid, episodes.
"""

from __future__ import annotations

import csv
import io

import pytest

from tests import golden_results as G


def _rows(text: str) -> list[dict]:
    return list(csv.DictReader(io.StringIO(text)))


def _golden(name: str, physics: str):
    path = G.golden_dir(physics) / name
    if not path.is_file():
        pytest.skip(f"no golden results for this CPU's vector ISA ({path.parent.name}): record them with tests/golden_results.py")
    return path


def _assert_same(got_text: str, path):
    name = path.name
    want = _rows(path.read_text())
    got = _rows(got_text)
    assert len(got) == len(want) == G.N
    diffs = [(w["id"], k, w[k], g.get(k)) for w, g in zip(want, got) for k in w if g.get(k) != w[k]]
    assert not diffs, f"{len(diffs)} values differ from {name}; first: {diffs[:5]}"


@pytest.mark.slow
@pytest.mark.parametrize("physics", sorted(G.PHYSICS))
def test_nominal_reproduces_golden_results(tmp_path, physics):
    path = _golden("nominal_controller_3mm_64.csv", physics)
    _assert_same(G.nominal_csv(tmp_path, physics), path)


@pytest.mark.slow
@pytest.mark.parametrize("physics", sorted(G.PHYSICS))
def test_deterministic_tiny_residual_reproduces_golden_results(tmp_path, physics):
    path = _golden("tiny_residual_controller_3mm_64.csv", physics)
    ckpt = G.tiny_residual_checkpoint(tmp_path, physics)
    _assert_same(G.residual_csv(tmp_path, ckpt, physics), path)


def test_the_arithmetic_family_is_a_measured_one_only_for_a_measured_combination(monkeypatch):
    """bookrl.numerics: Intel with AVX-512 everywhere is 'avx512', AMD with AVX2 everywhere 'avx2'; anything else names
    its parts (an AMD CPU whose PyTorch dispatches AVX-512 kernels trains the tiny residual differently: measured)."""
    import torch

    from bookrl import numerics

    def family(cap, vendor, blas, mkl=None):
        monkeypatch.setattr(torch.backends.cpu, "get_cpu_capability", lambda: cap)
        monkeypatch.setattr(numerics, "cpu_vendor", lambda: vendor)
        monkeypatch.setattr(numerics, "openblas_kernels", lambda: blas)
        if mkl is None:
            monkeypatch.delenv("MKL_ENABLE_INSTRUCTIONS", raising=False)
        else:
            monkeypatch.setenv("MKL_ENABLE_INSTRUCTIONS", mkl)
        return numerics.vector_isa.__wrapped__()

    assert family("AVX512", "intel", "sapphirerapids") == "avx512"
    assert family("AVX2", "amd", "zen") == family("AVX2", "amd", "haswell") == "avx2"
    assert family("AVX512", "amd", "haswell") == "avx512_amd_haswell"
    assert family("AVX512", "amd", "skylakex") == "avx512_amd_skylakex"  # OPENBLAS_CORETYPE=SkylakeX: 10 of 64 rows moved
    assert family("AVX2", "intel", "haswell") == "avx2_intel_haswell"  # not measured: no recorded results apply
    assert family("AVX512", "intel", "skylakex", mkl="AVX2") == "avx512_intel_skylakex_mkl-avx2"
    assert family("DEFAULT", "amd", "haswell") == "default_amd_haswell"
