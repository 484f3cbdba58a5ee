"""The bank protocols: every (controller, checkpoint) run on the same frozen bank of each sweep point.

Written into the run dir: results/<bank>__<run>.csv (one row per condition), protocol_summary.json (one
summary per run, the schema that bookrl.reporting reads), aggregate.json (mean and sample SD over the
checkpoints of each controller), figures (PNG + PDF; bookrl.protocols.writers). A multirun's jobs are
collected afterwards (collect_sweep).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from omegaconf import OmegaConf

from bookrl import banks
from bookrl.analysis.stats import seed_aggregate
from bookrl.errors import positive_int, require
from bookrl.protocols.runs import plan_runs, run_summary
from bookrl.protocols.writers import draw_figures
from bookrl.scenario import take

AGGREGATE_SHOWN = ("controller", "bank", "point", "n", "mean", "sd", "n_seeds")  # per aggregate, in the last line
# Sweep values (mm, or x the training perturbation range) this close are the same point (protocol.point=...).
SWEEP_POINT_ABS_TOL = 1e-9


def select_points(p) -> list[dict]:
    points = [dict(OmegaConf.to_container(pt, resolve=True)) for pt in p.points]
    require(len(points) > 0, f"protocol '{p.name}' lists no points")
    if p.get("point", None) is None:
        return points
    try:
        want = float(p.point)
    except (TypeError, ValueError):
        want = math.nan
    chosen = [pt for pt in points if math.isclose(float(pt["x"]), want, abs_tol=SWEEP_POINT_ABS_TOL)]
    require(
        len(chosen) == 1,
        f"protocol.point={p.point} not a sweep point of '{p.name}'; allowed: "
        + ", ".join(f"{float(pt['x']):g}" for pt in points),
    )
    return chosen


def aggregate(summaries: list[dict]) -> list[dict]:
    """Mean and sample SD of the success rate over checkpoints, per (controller, bank), in first-seen order."""
    groups: dict[tuple, list[dict]] = {}
    for s in summaries:
        groups.setdefault((s["controller"], s["bank"]), []).append(s)
    out = []
    for (controller, bank), g in groups.items():
        agg = seed_aggregate([s["success_rate"] for s in g])
        out.append(
            {
                "protocol": g[0]["protocol"],
                "controller": controller,
                "bank": bank,
                "robot": g[0]["robot"],
                "clearance_mm": g[0]["clearance_mm"],
                "perturbation_scale": g[0]["perturbation_scale"],
                "point": g[0].get("point"),
                "n": g[0]["n"],
                "mean": agg["mean"],
                "sd": agg["sd"],
                "n_seeds": agg["n_seeds"],
                "rates": [s["success_rate"] for s in g],
                "seeds": [s.get("seed") for s in g],
            }
        )
    return out


def run_bank_protocol(cfg, out_dir: Path) -> dict:
    from bookrl import checkpoint as ckpt
    from bookrl.robot import robot_from_cfg
    from bookrl.sim.pool_cache import ScenePools

    p = cfg.protocol
    robot = robot_from_cfg(cfg.robot)
    points = select_points(p)
    runs = plan_runs(p.runs, **ckpt.env_requirements(cfg.env), cfg=cfg)
    n = None if p.get("n", None) is None else positive_int(p.n, "protocol.n")
    progress = bool(cfg.eval.progress)
    res_dir = out_dir / "results"
    res_dir.mkdir(parents=True, exist_ok=True)
    summaries = []
    with ScenePools() as pools:  # every run on the scenes built for the first: runs differ in controllers only
        for pt in points:
            summaries += _bank_point(cfg, p, pt, runs, n, robot, res_dir, progress, pools)
    (out_dir / "protocol_summary.json").write_text(json.dumps(summaries, indent=1))
    agg = aggregate(summaries)
    (out_dir / "aggregate.json").write_text(json.dumps(agg, indent=1))
    figures = draw_figures(p, points, summaries, out_dir)
    return {
        "protocol": str(p.name),
        "robot": robot.name,
        "out_dir": str(out_dir),
        "runs": len(summaries),
        "aggregate": [{k: a[k] for k in AGGREGATE_SHOWN} for a in agg],
        "figures": figures,
    }


def _bank_point(cfg, p, pt, runs, n, robot, res_dir: Path, progress: bool, pools) -> list[dict]:
    """Every run of a bank protocol on one sweep point's frozen bank (the same bank for every controller)."""
    from bookrl.episodes import evaluate_rows
    from bookrl.evaluation import setting, write_results

    rows, recipe = banks.load(str(pt["bank"]), cfg.env, robot.dof)
    if n is not None:
        require(n <= recipe["n"], f"protocol.n={n} exceeds bank '{pt['bank']}' size {recipe['n']}")
        rows = take(rows, slice(0, n))
    summaries = []
    for run in runs:
        results, wall = evaluate_rows(cfg, run["controller"], run["checkpoint"], rows, progress, pools=pools)
        path = res_dir / f"{pt['bank']}__{run['tag']}.csv"
        write_results(path, results)
        s = run_summary(
            str(p.name),
            run,
            results,
            robot.name,
            pt["bank"],
            recipe["clearance_mm"],
            recipe["perturbation_scale"],
            wall,
            path,
            x=pt["x"],
            env_setting=setting(cfg),
        )
        summaries.append(s)
        print(
            f"{p.name} {pt['bank']} {run['tag']}: success {s['success_rate']:.3f} "
            f"[{s['ci_low']:.3f}, {s['ci_high']:.3f}] n={s['n']} ({wall:.1f} s)",
            file=sys.stderr,
            flush=True,
        )
    return summaries


def collect_sweep(p, sweep_dir: Path) -> dict:
    """Aggregate every protocol_summary.json below sweep_dir (its jobs) and draw the sweep figure."""
    summaries = []
    for f in sorted(sweep_dir.rglob("protocol_summary.json")):
        if f.parent == sweep_dir:
            continue
        summaries.extend(s for s in json.loads(f.read_text()) if s.get("protocol") == str(p.name))
    require(len(summaries) > 0, f"no protocol_summary.json of '{p.name}' under {sweep_dir}")
    banks_done = {s["bank"] for s in summaries}
    points = [dict(OmegaConf.to_container(pt, resolve=True)) for pt in p.points]
    points = [pt for pt in points if pt["bank"] in banks_done]
    agg = aggregate(summaries)
    (sweep_dir / "aggregate.json").write_text(json.dumps(agg, indent=1))
    figures = draw_figures(p, points, summaries, sweep_dir)
    return {
        "protocol": str(p.name),
        "out_dir": str(sweep_dir),
        "runs": len(summaries),
        "aggregate": [{k: a[k] for k in AGGREGATE_SHOWN} for a in agg],
        "figures": figures,
    }
