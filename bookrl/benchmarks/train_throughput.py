"""Training throughput: PPO batches at the configured train sizes through bookrl.training itself, timed from
its CSV log per curriculum stage, with a reference configuration (bench.reference) measured alternately."""

from __future__ import annotations

import sys

import numpy as np

from bookrl.errors import positive_int


def bench_train(cfg) -> dict:
    """bench.mode=train: the configured training and (bench.reference non-empty) a reference configuration, measured
    alternately bench.repeats times each in this run; each figure is the best of its repeats (the least disturbed
    by other load), and train_ratio_vs_reference compares the two, e.g. 2 collectors against 1:
        'bench.reference=["train.collector.backend=local","train.collector.num_collectors=1","env.num_workers=2"]'"""
    from bookrl.benchmarks.env_throughput import alternately

    runs, ref_runs, overrides, repeats = alternately(cfg, measure_train)
    out = max(runs, key=lambda r: r["train_tps"])
    out["repeats"] = repeats
    if ref_runs:
        ref = max(ref_runs, key=lambda r: r["train_tps"])
        out["reference"] = {"overrides": overrides, **ref}
        out["train_ratio_vs_reference"] = round(out["train_tps"] / ref["train_tps"], 3)
    return out


def measure_train(cfg) -> dict:
    """bench.train_batches PPO batches at the configured train sizes (the paper's by
    default: 256 x 32, 10 epochs of one 8192 minibatch) in each curriculum stage, through bookrl.training
    itself; per-batch collection and update times come from its CSV log. The first batch of each stage
    (start-up, stage switch) is left out of the rates."""
    import tempfile
    from pathlib import Path

    from omegaconf import OmegaConf

    from bookrl.analysis.scalar_logs import load_csv_scalars
    from bookrl.training import train

    batches = positive_int(cfg.bench.train_batches, "bench.train_batches")
    run_cfg = cfg.copy()
    OmegaConf.set_struct(run_cfg, False)
    t = run_cfg.train
    fpb = int(t.frames_per_batch)
    t.total_frames = 2 * (batches + 1) * fpb
    t.curriculum.switch_frac = 0.5
    t.eval_every_frames, t.eval_n, t.log_every_batches = 0, 0, 1
    t.checkpoint_every_frames = t.total_frames
    run_cfg.logger.backend = "csv"
    run_cfg.resume = None
    if str(run_cfg.controller.mode) == "nominal":  # the default composition: bench the paper's residual
        run_cfg.controller.mode = "residual"
    with tempfile.TemporaryDirectory() as tmp:
        train(run_cfg, Path(tmp))
        sc = load_csv_scalars(Path(tmp) / "logs")
    collect, update, broad = (sc[k][1] for k in ("perf/collect_s", "perf/update_s", "perf/collected_broad"))
    stage = broad > 0.5
    keep = np.ones(len(stage), bool)
    keep[0] = False
    keep[np.flatnonzero(np.diff(stage.astype(int)) != 0) + 1] = False  # first batch of the broad stage
    rate = lambda m: fpb * int(m.sum()) / float((collect[m] + update[m]).sum())  # noqa: E731
    out = {
        "train_tps": round(rate(keep), 1),
        "collect_tps": round(fpb * int(keep.sum()) / float(collect[keep].sum()), 1),
        "update_s_per_batch": round(float(update[keep].mean()), 3),
        "narrow_tps": round(rate(keep & ~stage), 1) if (keep & ~stage).any() else None,
        "broad_tps": round(rate(keep & stage), 1) if (keep & stage).any() else None,
        "batches_timed": int(keep.sum()),
        "frames_per_batch": fpb,
        "epochs": int(t.epochs),
        "minibatch_size": int(t.minibatch_size),
        "num_envs": int(t.num_envs),
        "num_workers": int(cfg.env.num_workers),  # per collector
        "collector_backend": str(t.collector.backend),
        "num_collectors": int(t.collector.num_collectors),
        "torch_threads": int(t.torch_threads),
    }
    print(
        f"train: {out['train_tps']:.0f} transitions/s end to end (narrow {out['narrow_tps']}, broad "
        f"{out['broad_tps']}); collection {out['collect_tps']:.0f}/s; update {out['update_s_per_batch']:.2f} s "
        f"per batch of {fpb}",
        file=sys.stderr,
    )
    return out
