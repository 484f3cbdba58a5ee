"""Measure contact-model levers: overlap, shelf force, success and wall time per override set.

    python scripts/contact_levers.py --bank clearance_1mm --n 32 \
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

from hydra import compose, initialize_config_dir

from bookrl.cli import CONF_DIR
from bookrl.evaluate import evaluate


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("settings", nargs="+", help="one string of Hydra overrides per setting")
    ap.add_argument("--bank", default="clearance_1mm")
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--experiment", default="nominal")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--num-envs", type=int, default=32)
    ap.add_argument("--num-workers", type=int, default=2)
    args = ap.parse_args()
    rows = []
    print("| setting | success | overlap median / p90 / max (mm) | vertical p90 / max (mm) | force median / p90 / max (N) | wall (s) |")
    print("|---|---|---|---|---|---|")
    for setting in args.settings:
        overrides = [f"+experiment={args.experiment}", f"eval.bank={args.bank}", f"eval.n={args.n}",
                     "eval.progress=false", f"env.num_envs={args.num_envs}", f"env.num_workers={args.num_workers}"]
        if args.checkpoint:
            overrides.append(f"checkpoint={args.checkpoint}")
        overrides += setting.split()
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose(config_name="config", overrides=overrides)
        with tempfile.TemporaryDirectory() as tmp:
            s = evaluate(cfg, Path(tmp))
        o, v, f = s["overlap_mm"], s["vertical_overlap_mm"], s["peak_force_n"]
        print(f"| `{setting or 'as configured'}` | {s['success_rate']:.1%} | {o['median']:.2f} / {o['p90']:.2f} / "
              f"{o['max']:.2f} | {v['p90']:.2f} / {v['max']:.2f} | {f['median']:.0f} / {f['p90']:.0f} / {f['max']:.0f} "
              f"| {s['wall_s']:.1f} |", flush=True)
        rows.append({"setting": setting, **{k: s[k] for k in ("success_rate", "failures", "overlap_mm",
                                                              "vertical_overlap_mm", "peak_force_n", "wall_s")}})
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
