"""Could a stalled episode end before the timeout with its outcome unchanged? Only if it reaches a fixed point.

A deterministic policy on a deterministic simulator repeats itself forever once its whole state repeats. The
rest of such an episode changes no outcome and no metric, so it could be cut short exactly. This script re-runs
bank rows in one process. On every control step it fingerprints each scene: every body's base pose and velocity,
every joint's state, every link's state and every contact point PyBullet reports, together with the commanded
TCP target and the policy's action. For each row that ends `stalled`, it prints the last step at which that
fingerprint changed. It also prints how far the action and the target still move over the last second.
Usage (the last stdout line is a JSON summary):
  python experiments/stalls/stall_fixed_point.py policies/ppo_only_ppo10M_s0.pt --first 16
PyBullet's contact caches (warm-start impulses) are not visible through its API. A repeated fingerprint is
therefore necessary for a fixed point but not proof of one, so a row with no change at the end would still need
checking. A row whose fingerprint still changes at its last step is certainly not at a fixed point.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository root

from bookrl.config import compose_config  # noqa: E402
from bookrl.episodes import run_controller  # noqa: E402
from bookrl.errors import require  # noqa: E402
from bookrl.evaluation import scenario_rows  # noqa: E402
from bookrl.scenario import take  # noqa: E402
from bookrl.sim.fingerprint import scene_fingerprint  # noqa: E402


def trace(cfg, rows, data):
    """Per control step: the condition each scene runs, its fingerprint, its TCP target and its action."""
    log = []

    def wrap(act0, env):
        require(env.task.pool.local is not None, "the scenes must run in this process (env.num_workers=0)")
        task, scenes = env.task, env.task.pool.local.scenes

        def act(td):
            td = act0(td)
            action = td["action"].numpy().copy()
            prints = [scene_fingerprint(s.c) + task.tgt_pos[k].tobytes() + action[k].tobytes() for k, s in enumerate(scenes)]
            log.append((td["condition"].reshape(-1).numpy().copy(), prints, task.tgt_pos.copy(), action))
            return td

        return act

    results = run_controller(cfg, rows, len(rows["index"]), data=data, wrap_act=wrap)
    return log, results


def stalled_rows(log, results, hz: float) -> list[dict]:
    out = []
    for i, r in enumerate(results):
        if r["failure_mode"] != "stalled":
            continue
        seq = [(t, int(np.flatnonzero(cond == i)[0])) for t, (cond, *_rest) in enumerate(log) if np.any(cond == i)]
        prints = [log[t][1][k] for t, k in seq]
        changes = [j for j in range(1, len(prints)) if prints[j] != prints[j - 1]]
        last_s = slice(-int(hz), None)  # the last second of the episode
        tgt = np.array([log[t][2][k] for t, k in seq])[last_s]
        act = np.array([log[t][3][k] for t, k in seq])[last_s]
        out.append(
            {
                "row": i,
                "steps": len(prints),
                "last_change_step": changes[-1] if changes else 0,
                "distinct_last_second": len(set(prints[last_s])),
                "action_step_change_max": float(np.abs(np.diff(act, axis=0)).max()),
                "target_step_change_max_mm": float(np.abs(np.diff(tgt, axis=0)).max() * 1000),
            }
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--first", type=int, default=16, help="the first N rows of the bank (default 16)")
    ap.add_argument("--bank", default="controller_3mm")
    args = ap.parse_args(argv)
    require(args.first > 0, f"--first must be a positive number of rows, got {args.first}")
    from bookrl.checkpoint import checked_policy, load
    from bookrl.robot import robot_from_cfg

    mode = str(load(args.checkpoint)["meta"]["mode"])
    cfg = compose_config([f"+experiment={mode}", f"checkpoint={args.checkpoint}", f"eval.bank={args.bank}", "env.num_workers=0"])
    data = checked_policy(args.checkpoint, cfg)
    rows, *_ = scenario_rows(cfg, robot_from_cfg(cfg.robot).dof)
    log, results = trace(cfg, take(rows, np.arange(min(args.first, len(rows["index"])))), data)
    per_row = stalled_rows(log, results, float(cfg.env.control_hz))
    require(per_row, f"none of the first {args.first} rows ended stalled")
    for r in per_row:
        print(
            f"row {r['row']:4d}: {r['steps']} steps, state last changed at step {r['last_change_step']}, "
            f"{r['distinct_last_second']} distinct states in the last second; per-step change there: "
            f"action <= {r['action_step_change_max']:.2e}, target <= {r['target_step_change_max_mm']:.2e} mm"
        )
    summary = {"checkpoint": args.checkpoint, "bank": args.bank, "rows": args.first, "stalled": len(per_row)}
    summary["still_changing_at_timeout"] = sum(r["last_change_step"] == r["steps"] - 1 for r in per_row)
    summary["action_step_change_max_median"] = float(np.median([r["action_step_change_max"] for r in per_row]))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    from bookrl.cli import cli_guard

    sys.exit(cli_guard(main)())  # a BookRLError: one line on stderr, exit code 2
