"""Golden per-condition results: the restructuring must reproduce them exactly.

Two runs on the first 64 conditions of the frozen bank `controller_3mm`:
- the nominal controller;
- a residual policy trained deterministically by `train=tiny` (seed 0, one torch thread), so the
  whole training path (collector, GAE, PPO loss, normaliser, checkpoint) and the residual
  evaluation path are covered.

    python tests/golden_results.py [stiff|soft]   # (re)write tests/golden/PHYSICS/ISA/*.csv for this machine's ISA

One set per physics model: `stiff` is the default (conf/env/default.yaml, the task's verdict), `soft` the soft
model under the paper's verdict (env=soft env.success.max_overlap_mm=null), on which the earlier figures rest.
`tests/test_golden.py` recomputes both and compares the results.csv text row by row, against the files of
this machine's vector ISA (bookrl.numerics: per-episode results reproduce bit for bit only within one).
Rewrite them only when physics changes on purpose, or to record an ISA that has none yet.
"""

from __future__ import annotations

import sys
from pathlib import Path

GOLDEN_ROOT = Path(__file__).resolve().parent / "golden"
BANK, N = "controller_3mm", 64
PHYSICS = {"stiff": [], "soft": ["env=soft", "env.success.max_overlap_mm=null"]}
EVAL = [f"eval.bank={BANK}", f"eval.n={N}", "eval.progress=false", "env.num_envs=16", "env.num_workers=2"]
# fp32: the golden residual was captured before train.precision existed (bf16 is an intentional change of the
# update's arithmetic, checked by its own test and by a train=quick run: docs/performance.md)
# float32 statistics: likewise captured before float64 became train.obs_stats_dtype's default (float64 statistics are
# checked by tests/test_obs_norm.py and by the learner cross-check's ablation, experiments/learner_crosscheck)
TRAIN = [
    "+experiment=residual",
    "train=tiny",
    "train.torch_threads=1",
    "train.precision=fp32",
    "train.obs_stats_dtype=float32",
    "seed=0",
]


def golden_dir(physics: str) -> Path:
    """tests/golden/PHYSICS/ISA: the golden results of a physics model on this machine's vector ISA
    (bookrl.numerics.vector_isa)."""
    from bookrl.numerics import vector_isa

    return GOLDEN_ROOT / physics / vector_isa()


def _cfg(overrides):
    from bookrl.config import compose_config

    return compose_config(overrides)


def nominal_csv(tmp: Path, physics: str) -> str:
    from bookrl.evaluation import evaluate

    evaluate(_cfg([*PHYSICS[physics], "+experiment=nominal", *EVAL]), tmp / "nominal")
    return (tmp / "nominal" / "results.csv").read_text()


def tiny_residual_checkpoint(tmp: Path, physics: str) -> Path:
    from bookrl.training import train

    return train(_cfg([*PHYSICS[physics], *TRAIN]), tmp / "train")


def residual_csv(tmp: Path, checkpoint: Path, physics: str) -> str:
    from bookrl.evaluation import evaluate

    evaluate(_cfg([*PHYSICS[physics], "+experiment=residual", f"checkpoint={checkpoint}", *EVAL]), tmp / "residual")
    return (tmp / "residual" / "results.csv").read_text()


def main() -> None:
    import tempfile

    physics = sys.argv[1] if len(sys.argv) > 1 else "stiff"
    if physics not in PHYSICS:
        raise SystemExit(f"physics={physics!r} not allowed; one of {sorted(PHYSICS)}")
    out = golden_dir(physics)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        (out / "nominal_controller_3mm_64.csv").write_text(nominal_csv(tmp, physics))
        ckpt = tiny_residual_checkpoint(tmp, physics)
        (out / "tiny_residual_controller_3mm_64.csv").write_text(residual_csv(tmp, ckpt, physics))
    print(f"wrote golden results to {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
