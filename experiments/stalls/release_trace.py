"""Why a stalled episode is never released: the release signal of each control step, traced.

Re-runs bank rows with a shipped (or any) policy and records, on every control step, the nominal's release
request, the policy's release column a_g (deterministic, as evaluated), the perceived slot-frame errors against
the nominal's alignment gates, and the true ones. For the rows that end `stalled` it prints, over the steps on
which the book is grasped at or past the nominal's release depth:
  - how often the nominal requested the release, and how often each of its gates was open;
  - the policy's a_g (the fused release fires above 0.5: nominal + a_g for the residual, a_g for ppo_only);
  - the chance that the release would have fired within one second had a_g been sampled as in training,
    tanh(mean + std * N(0, 1)) with the policy's learned std (the evaluation uses the mean);
  - perceived and true lateral error, and the fused lateral and forward commands (in per-step limits).
Usage (the last stdout line is a JSON summary):
  python experiments/stalls/release_trace.py policies/residual_ppo10M_s0.pt \
      --results experiments/stalls/results/stalls_10M/s0_paper_release.csv
  python experiments/stalls/release_trace.py policies/residual_ppo10M_s1.pt --first 200        (every row of the first 200)
The book pose the robot has is the perceived one (bookrl.task.book_pose); the gates are conf/nominal/*.yaml's.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository root

from bookrl.analysis.release import release_chance  # noqa: E402
from bookrl.config import compose_config  # noqa: E402
from bookrl.control.fusion import RELEASE_COLUMN, RELEASE_THRESHOLD, fuse  # noqa: E402
from bookrl.control.nominal import gates  # noqa: E402
from bookrl.episodes import run_controller  # noqa: E402
from bookrl.errors import require  # noqa: E402
from bookrl.evaluation import scenario_rows  # noqa: E402
from bookrl.scenario import take  # noqa: E402
from bookrl.task.phase import PHASE_GRASPED  # noqa: E402

GATES = ("lateral", "vertical", "yaw", "pitch")  # the nominal's alignment gates (bookrl.control.nominal.gates)
FIELDS = ("cond", "phase", "nom_ag", "pol_ag", "lat", "depth", "true_lat") + tuple(f"gate_{k}" for k in GATES)
FIELDS += ("nom_y", "fused_y", "nom_x", "fused_x")  # nominal and fused lateral and forward commands, per-step limits


def trace(cfg, rows, data):
    """Per control step, (steps, scenes) arrays of FIELDS; the results of the rows; the nominal's gains; the
    policy's learned release std."""
    from bookrl.checkpoint import restore_policy
    from bookrl.policy import release_std

    log = {k: [] for k in FIELDS}
    got = {}

    def wrap(act0, env):
        task = env.task
        got["std"] = release_std(restore_policy(data, env.action_spec)[0])
        got["gains"] = task.ctrl.spec.gains

        def act(td):
            td = act0(td)
            nom, pol, s = task.nominal(), td["action"].numpy(), task.seen_state
            fused = fuse(task.controller_mode, nom, pol)  # the controller's fusion (bookrl.control.fusion)
            step = {
                "cond": td["condition"].reshape(-1).numpy(),
                "phase": task.phase,
                "nom_ag": nom[:, RELEASE_COLUMN],
                "pol_ag": pol[:, RELEASE_COLUMN],
                "lat": s.lateral,
                "depth": s.lead_depth,
                "true_lat": task.true_state.lateral,
                "nom_y": nom[:, 1],
                "fused_y": fused[:, 1],
                "nom_x": nom[:, 0],
                "fused_x": fused[:, 0],
            }
            step.update({f"gate_{k}": v for k, v in gates(s, task.ctrl.spec.gains).items()})
            for k, v in step.items():
                log[k].append(np.array(v, dtype=np.float64, copy=True))
            return td

        return act

    results = run_controller(cfg, rows, len(rows["index"]), data=data, wrap_act=wrap)
    return {k: np.stack(v) for k, v in log.items()}, results, got["gains"], got["std"]


def stall_rows(log, results, ids, g, mode: str, std: float, hz: float) -> list[dict]:
    """Per row that ended stalled, its release signal over the steps grasped at or past the release depth."""
    out = []
    for i, r in enumerate(results):
        on = (log["cond"][:, i] >= 0) & (log["phase"][:, i] == PHASE_GRASPED) & (log["depth"][:, i] >= g.release_depth_m)
        if r["failure_mode"] != "stalled" or not on.any():
            continue
        x = {k: log[k][on, i] for k in FIELDS}
        out.append(
            {
                "id": ids[i],
                "stall_s": on.sum() / hz,
                "nominal_requests": float((x["nom_ag"] > RELEASE_THRESHOLD).mean()),
                **{f"gate_{k}_open": float(x[f"gate_{k}"].mean()) for k in GATES},
                "policy_ag": float(np.median(x["pol_ag"])),
                "policy_ag_max": float(x["pol_ag"].max()),
                "sampled_release_within_1s": release_chance(x["pol_ag"], x["nom_ag"], mode, std, int(hz)),
                "perceived_lateral_mm": float(np.median(np.abs(x["lat"])) * 1000),
                "true_lateral_mm": float(np.median(np.abs(x["true_lat"])) * 1000),
                "fused_lateral": float(np.median(x["fused_y"])),
                "nominal_lateral": float(np.median(x["nom_y"])),
                "fused_forward": float(np.median(x["fused_x"])),
                "nominal_forward": float(np.median(x["nom_x"])),
            }
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--results", help="a results.csv: trace its rows that ended `stalled`")
    ap.add_argument("--first", type=int, help="trace every one of the first N rows instead")
    ap.add_argument("--k", type=int, default=64, help="--results: at most this many of its stalled rows (default 64)")
    ap.add_argument("--bank", default="controller_3mm")
    ap.add_argument("--experiment", default=None, help="default: the checkpoint's controller (residual | ppo_only)")
    args = ap.parse_args(argv)
    require((args.results is None) != (args.first is None), "give --results CSV or --first N")
    from bookrl.checkpoint import checked_policy, load
    from bookrl.robot import robot_from_cfg

    mode = args.experiment or str(load(args.checkpoint)["meta"]["mode"])
    cfg = compose_config([f"+experiment={mode}", f"checkpoint={args.checkpoint}", f"eval.bank={args.bank}", "env.num_workers=0"])
    data = checked_policy(args.checkpoint, cfg)
    rows, *_ = scenario_rows(cfg, robot_from_cfg(cfg.robot).dof)
    if args.results:
        with open(args.results) as f:
            ids = [int(r["id"]) for r in csv.DictReader(f) if r["failure_mode"] == "stalled"][: args.k]
    else:
        ids = list(range(args.first))
    require(ids, "no rows to trace (no stalled row in --results?)")
    log, results, g, actor_std = trace(cfg, take(rows, np.array(ids)), data)
    per_row = stall_rows(log, results, ids, g, mode, actor_std, float(cfg.env.control_hz))
    require(per_row, f"none of the {len(ids)} traced rows ended stalled past the release depth")
    keys = [k for k in per_row[0] if k != "id"]
    print(f"{len(per_row)} stalled rows of {len(ids)} traced ({args.checkpoint}, {mode}); release std {actor_std:.3f}")
    print(f"{'per row, over the stall':32s} {'p10':>8s} {'p50':>8s} {'p90':>8s}")
    summary = {"checkpoint": args.checkpoint, "controller": mode, "traced": len(ids), "stalled": len(per_row)}
    summary["release_std"] = actor_std
    for k in keys:
        v = np.array([r[k] for r in per_row])
        q = np.percentile(v, [10, 50, 90])
        print(f"{k:32s} {q[0]:8.3f} {q[1]:8.3f} {q[2]:8.3f}")
        summary[k] = [round(float(a), 4) for a in q]
    summary["rows_nominal_never_requests"] = int(sum(r["nominal_requests"] == 0 for r in per_row))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    from bookrl.cli import cli_guard

    sys.exit(cli_guard(main)())  # a BookRLError: one line on stderr, exit code 2
