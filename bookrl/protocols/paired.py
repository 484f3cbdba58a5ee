"""The paired protocol: controller A and controller B on the same matched conditions (levels x perturbations
x shelf locations), their 2x2 table and McNemar's test; the files it writes are bookrl.protocols.writers'."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from bookrl.analysis.stats import paired_table
from bookrl.errors import positive_int, require
from bookrl.protocols.runs import plan_runs
from bookrl.protocols.writers import write_paired
from bookrl.scenario import paired_scenarios, take
from bookrl.task.book_pose import book_pose_of

# Smallest clearance of a paired level: a smaller value was almost surely given in metres, not mm.
MIN_PAIRED_CLEARANCE_MM = 0.1


def paired_conditions(env_cfg, p, dof: int) -> dict:
    """The paired protocol's matched conditions (scenario.paired_scenarios) from its config `p`:
    levels x 10 perturbations at p.clearances_mm, the target gap at p.locations (the blocking
    factor), start offsets +-p.lateral_mm and +-p.yaw_deg, shelf layout from p.seed / p.shared_layout,
    and with p.slot_error=drawn a perceived-slot-frame error per condition (none when unset)."""
    clearances_mm = [float(c) for c in p.clearances_mm]
    locations = [int(s) for s in p.locations]
    require(len(clearances_mm) > 0, "paired: no constraint levels (protocol.clearances_mm is empty)")
    require(len(locations) > 0, "paired: no shelf locations (protocol.locations is empty)")
    for c in clearances_mm:
        require(c >= MIN_PAIRED_CLEARANCE_MM, f"paired: clearance {c:g} mm too small (clearances are in mm, e.g. 3.84)")
    return paired_scenarios(
        env_cfg,
        dof,
        [c / 1000.0 for c in clearances_mm],
        locations,
        float(p.lateral_mm) / 1000.0,
        float(p.yaw_deg),
        int(p.seed),
        bool(p.shared_layout),
        slot_error_of(p),
    )


def slot_error_of(p) -> str:
    """protocol.slot_error, 'none' where a paired config predates the key."""
    return str(p.get("slot_error", None) or "none")


def paired_tables(rows: dict, res_a: list[dict], res_b: list[dict], levels: list[str]) -> dict:
    """Overall and per-level 2x2 tables (stats.paired_table) and per-location marginal rates; overall_paper: the
    overall table on the paper's verdict (identical with fixed neighbours)."""
    sa = np.array([r["success"] for r in res_a], bool)
    sb = np.array([r["success"] for r in res_b], bool)
    pa, pb = (np.array([r["success_paper"] for r in res], bool) for res in (res_a, res_b))
    out = {"overall": paired_table(sa, sb), "overall_paper": paired_table(pa, pb), "levels": {}, "locations": {}}
    for li, name in enumerate(levels):
        m = rows["level"] == li
        if m.any():
            clearance_mm = float(rows["clearance_m"][m][0] * 1000)
            out["levels"][name] = {**paired_table(sa[m], sb[m]), "clearance_mm": clearance_mm}
    for slot in sorted({int(s) for s in rows["slot_index"]}):
        m = rows["slot_index"] == slot
        out["locations"][str(slot)] = paired_table(sa[m], sb[m])
    return out


def _paired_runs(p, env, cfg=None) -> tuple[str, str, dict, list[dict]]:
    """(a, b, A's one run, B's runs: one per checkpoint, none when B has no checkpoint), checked against env."""
    from bookrl import checkpoint as ckpt

    a, b = str(p.controller_a), str(p.controller_b)
    need = ckpt.env_requirements(env)
    runs_a = plan_runs([{"controller": a, "checkpoints": p.get(a, None)}], **need, cfg=cfg)
    runs_b = plan_runs([{"controller": b, "checkpoints": p.get(b, None)}], **need, cfg=cfg)
    require(len(runs_a) == 1, f"paired: controller_a '{a}' needs exactly one checkpoint (protocol.{a}=[PATH])")
    return a, b, runs_a[0], runs_b


def _paired_setup(cfg, robot: str, levels_mm: dict) -> dict:
    """What paired.json records of the setup beside the tables (robot, rate, neighbours, conditions, book pose)."""
    return {
        "robot": robot,
        "control_hz": int(cfg.env.control_hz),
        "neighbours": str(cfg.env.neighbours),
        "levels_mm": levels_mm,
        "locations": [int(s) for s in cfg.protocol.locations],
        "slot_error": slot_error_of(cfg.protocol),
        "book_pose": book_pose_of(cfg.env),
    }


def run_paired(cfg, out_dir: Path) -> dict:
    from bookrl.episodes import evaluate_rows
    from bookrl.robot import robot_from_cfg
    from bookrl.sim.pool_cache import ScenePools

    p = cfg.protocol
    robot = robot_from_cfg(cfg.robot)
    levels = [str(x) for x in p.levels]
    clearances = [float(c) for c in p.clearances_mm]
    require(
        len(levels) == len(clearances),
        f"protocol.levels has {len(levels)} names but protocol.clearances_mm {len(clearances)} values",
    )
    rows = paired_conditions(cfg.env, p, robot.dof)
    if p.get("n", None) is not None:  # smoke runs: the first n perturbations of every level
        rows = take(rows, np.flatnonzero(rows["perturbation"] < positive_int(p.n, "protocol.n")))
    a, b, run_a, runs_b = _paired_runs(p, cfg.env, cfg)
    progress = bool(cfg.eval.progress)
    with ScenePools() as pools:  # controller B's runs on the scenes built for A's
        res_a, wall_a = evaluate_rows(cfg, a, run_a["checkpoint"], rows, progress, pools=pools)
        base_meta = _paired_setup(cfg, robot.name, dict(zip(levels, clearances)))
        out = {
            "protocol": "paired",
            "robot": robot.name,
            "out_dir": str(out_dir),
            "n": len(res_a),
            "rate": {a: float(np.mean([r["success"] for r in res_a]))},
            "tables": [],
        }
        if not runs_b:  # nothing to pair with: keep A's outcomes
            out_dir.mkdir(parents=True, exist_ok=True)
            from bookrl.evaluation import write_results

            write_results(out_dir / f"paired_{a}.csv", res_a)
            return out
        for run in runs_b:
            res_b, wall_b = evaluate_rows(cfg, b, run["checkpoint"], rows, progress, pools=pools)
            sub = out_dir if len(runs_b) == 1 else out_dir / run["tag"]
            tables = paired_tables(rows, res_a, res_b, levels)
            meta = {
                **base_meta,
                "checkpoint": run["checkpoint"],
                "seed": run["seed"],
                "train_frames": run["train_frames"],
                "wall_s": {a: round(wall_a, 2), b: round(wall_b, 2)},
                **{k: run[k] for k in ("policy_sha256", "transfer") if run.get(k)},
            }
            t = write_paired(sub, rows, res_a, res_b, (a, b), levels, tables, meta)["table"]
            print(
                f"paired {run['tag']}: {a} {tables['overall']['rate_a']:.3f}, {b} {tables['overall']['rate_b']:.3f}; "
                f"both {t['both_succeed']}, neither {t['both_fail']}, {a} only {t['a_only']}, {b} only {t['b_only']}; "
                f"McNemar p = {t['p_value']:.4g}",
                file=sys.stderr,
                flush=True,
            )
            out["rate"][run["tag"]] = tables["overall"]["rate_b"]
            out["tables"].append({"checkpoint": run["checkpoint"], "dir": str(sub), **t})
        return out
