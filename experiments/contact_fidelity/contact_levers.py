"""Measure contact-model levers: overlap, shelf force, success and wall time per override set.

    python experiments/contact_fidelity/contact_levers.py --bank clearance_1mm --n 32 \
        "" "env.contact.contact_erp=0.3" "env.solver_iterations=100"

Each argument is one lever setting (space-separated Hydra overrides, "" = the configuration as it
is); every setting runs the same first-n conditions of the bank with the chosen controller. Prints one
markdown row per setting and, last, one JSON list.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from bookrl import banks
from bookrl.config import compose_config
from bookrl.evaluation import evaluate
from bookrl.factory import make_task
from bookrl.scenario import take


def physics_cost_us(cfg, bank: str, scenes: int = 16, settle_steps: int = 60, rounds: int = 40) -> float:
    """CPU microseconds of physics per control step and scene (stepSimulation x substeps, no control):
    `scenes` in-process scenes reset to the bank's first rows, `settle_steps` nominal steps into
    contact, then `rounds` timed raw steps. Process CPU time, not wall time: other load on the
    machine stretches wall time but hardly this (compare settings of one run all the same)."""
    import time

    import numpy as np

    cfg = cfg.copy()
    cfg.env.num_workers = 0  # physics alone, no IPC
    task = make_task(cfg, num_envs=scenes, mode="nominal", contact_metrics=False)
    try:
        rows, _ = banks.load(bank, cfg.env, task.robot.dof)
        task.reset(None, take(rows, slice(0, scenes)))
        for _ in range(settle_steps):
            task.step(np.zeros((scenes, 6)))
        t0 = time.process_time()
        for _ in range(rounds):
            task.pool.raw_step(task.n_sub)
        return (time.process_time() - t0) / rounds / scenes * 1e6
    finally:
        task.close()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("settings", nargs="+", help="one string of Hydra overrides per setting")
    ap.add_argument("--bank", default="clearance_1mm")
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--experiment", default="nominal")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--num-envs", type=int, default=32)
    ap.add_argument("--num-workers", type=int, default=2)
    ap.add_argument("--cost", action="store_true", help="also time the physics per control step (in-process)")
    ap.add_argument("--cost-only", action="store_true", help="only the physics cost, no evaluation")
    args = ap.parse_args()
    rows = []
    print(
        "| setting | success | overlap median / p90 / max (mm) | vertical p90 / max (mm) | force median / p90 / max (N) "
        "| physics us/step/scene | wall (s) |"
    )
    print("|---|---|---|---|---|---|---|")
    for setting in args.settings:
        overrides = [
            f"+experiment={args.experiment}",
            f"eval.bank={args.bank}",
            f"eval.n={args.n}",
            "eval.progress=false",
            f"env.num_envs={args.num_envs}",
            f"env.num_workers={args.num_workers}",
        ]
        if args.checkpoint:
            overrides.append(f"checkpoint={args.checkpoint}")
        overrides += setting.split()
        cfg = compose_config(overrides)
        if args.cost_only:
            cost = physics_cost_us(cfg, args.bank)
            print(f"| `{setting or 'as configured'}` | {cost:.0f} |", flush=True)
            rows.append({"setting": setting, "physics_us": round(cost, 1)})
            continue
        with tempfile.TemporaryDirectory() as tmp:
            s = evaluate(cfg, Path(tmp))
        cost = physics_cost_us(cfg, args.bank) if args.cost else float("nan")
        o, v, f = s["overlap_mm"], s["vertical_overlap_mm"], s["peak_force_n"]
        print(
            f"| `{setting or 'as configured'}` | {s['success_rate']:.1%} | {o['median']:.2f} / {o['p90']:.2f} / "
            f"{o['max']:.2f} | {v['p90']:.2f} / {v['max']:.2f} | {f['median']:.0f} / {f['p90']:.0f} / {f['max']:.0f} "
            f"| {cost:.0f} | {s['wall_s']:.1f} |",
            flush=True,
        )
        rows.append(
            {
                "setting": setting,
                "physics_us": round(cost, 1),
                **{k: s[k] for k in ("success_rate", "failures", "overlap_mm", "vertical_overlap_mm", "peak_force_n", "wall_s")},
            }
        )
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
