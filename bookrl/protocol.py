"""The paper's evaluation protocols, one command each (SPEC "Evaluation protocols").

    python -m bookrl.protocol +protocol=controller_comparison protocol.residual=[a.pt,b.pt,c.pt] protocol.ppo_only=[...]
    python -m bookrl.protocol +protocol=robustness_clearance protocol.residual=[a.pt,b.pt,c.pt]
    python -m bookrl.protocol -m +protocol=robustness_clearance protocol.point=1,2,3,4,5 hydra/launcher=joblib ...
    python -m bookrl.protocol +protocol=robustness_perturbation protocol.residual=[...]
    python -m bookrl.protocol +protocol=deployment_matched protocol.residual=[...]
    python -m bookrl.protocol +protocol=paired protocol.residual=[a.pt]

Every (controller, checkpoint) is evaluated on the same frozen bank of each sweep point. Written into
the Hydra run dir: results/<bank>__<run>.csv (one row per condition), protocol_summary.json (one
summary per run, the schema of bookrl/report.py), aggregate.json (mean and sample SD over the
checkpoints of each controller), figures (PNG + PDF); the paired protocol writes paired.json,
paired_table.csv / .md and paired_conditions.csv instead. The last stdout line is one JSON object.
Controllers other than nominal are skipped, with a note on stderr, when no checkpoint is given.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import hydra
import numpy as np
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from bookrl import banks
from bookrl.analysis import paper
from bookrl.analysis.labels import PROTOCOLS
from bookrl.analysis.stats import paired_table, seed_aggregate, wilson_interval
from bookrl.cli import cli_guard, hydra_output_dir, run_main
from bookrl.errors import BookRLError, positive_int, require
from bookrl.scenario import paired_scenarios, take
from bookrl.task.book_pose import book_pose_of

NEEDS_NO_CHECKPOINT = ("nominal",)
AGGREGATE_SHOWN = ("controller", "bank", "point", "n", "mean", "sd", "n_seeds")  # per aggregate, in the last line
# Sweep values (mm, or x the training perturbation range) this close are the same point (protocol.point=...).
SWEEP_POINT_ABS_TOL = 1e-9


def note(msg: str) -> None:
    print(f"note: {msg}", file=sys.stderr, flush=True)


# ------------------------------------------------------------------ runs and checkpoints


def checkpoint_origin(path: str, controller: str, book_pose: str | None = None, forward_gate: bool | None = None) -> dict:
    """{seed, train_frames} of a checkpoint (bookrl.checkpoint.origin); fails early on a wrong checkpoint
    (or, given book_pose / forward_gate, one the env cannot run: bookrl.checkpoint.check_compatible)."""
    from bookrl import checkpoint as ckpt

    data = ckpt.load(path)
    ckpt.check_compatible(data, path, controller, book_pose=book_pose, forward_gate=forward_gate)
    return ckpt.origin(data)


def plan_runs(runs_cfg, book_pose: str | None = None, forward_gate: bool | None = None) -> list[dict]:
    """[{controller, checkpoint, seed, train_frames, tag}] in config order; controllers without checkpoints are skipped.
    book_pose: the run's env.observation.book_pose, which every checkpoint must have been trained with;
    forward_gate: the run's env.control.forward_gate (a checkpoint trained with the gate needs it)."""
    plan = []
    for entry in runs_cfg:
        controller = str(entry["controller"])
        ckpts = entry.get("checkpoints", None)
        ckpts = [] if ckpts is None else ([str(ckpts)] if isinstance(ckpts, str) else [str(c) for c in ckpts])
        if controller in NEEDS_NO_CHECKPOINT:
            plan.append(
                {
                    "controller": controller,
                    "checkpoint": None,
                    "seed": None,
                    "train_frames": None,
                    "fine_tuned": False,
                    "tag": controller,
                }
            )
            continue
        if not ckpts:
            note(f"controller '{controller}' skipped: no checkpoints (protocol.{controller}=[a.pt,b.pt,...])")
            continue
        for k, path in enumerate(ckpts):
            plan.append(
                {
                    "controller": controller,
                    "checkpoint": path,
                    **checkpoint_origin(path, controller, book_pose, forward_gate),
                    "tag": f"{controller}_{k}",
                }
            )
    return plan


def run_summary(protocol, run, results, robot, bank, clearance_mm, scale, wall, path, x=None, env_setting=None) -> dict:
    from bookrl.evaluation import summarise

    s = summarise(results, run["controller"], robot, bank, clearance_mm, scale, wall, path, env_setting)
    k = sum(r["success"] for r in results)
    lo, hi = wilson_interval(k, s["n"])
    out = {
        "protocol": protocol,
        **s,
        "successes": int(k),
        "ci_low": lo,
        "ci_high": hi,
        "seed": run["seed"],
        "train_frames": run["train_frames"],
        "fine_tuned": run["fine_tuned"],
        "checkpoint": run["checkpoint"],
        "run": run["tag"],
    }
    if x is not None:
        out["point"] = float(x)
    return out


# ------------------------------------------------------------------ bank protocols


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


def draw_figures(p, points: list[dict], summaries: list[dict], out_dir: Path) -> list[str]:
    """controller_bars per point (figure: bars) or robustness_curves over the points (figure: curves),
    with the paper's values (bookrl.analysis.paper) as markers."""
    from bookrl.analysis.figures import controller_bars, robustness_curves

    controllers = list(dict.fromkeys(s["controller"] for s in summaries))
    if not controllers:
        return []
    by = {}
    for s in summaries:
        by.setdefault((s["controller"], s["bank"]), []).append(s["success_rate"])
    written = []
    if str(p.figure) == "bars":
        for pt in points:
            res = {c: by[(c, pt["bank"])] for c in controllers if (c, pt["bank"]) in by}
            stem = str(p.name) if len(points) == 1 else f"{p.name}_{pt['bank']}"
            ref = paper.point_percents(str(p.name), pt["x"])
            png, _ = controller_bars(res, out_dir, stem=stem, title=str(p.title), paper=ref or None)
            written.append(str(png))
        return written
    if len(points) < 2:  # one job of a multirun: the collector draws the sweep when all jobs are done
        return written
    xs = [float(pt["x"]) for pt in points]
    series = {c: [by.get((c, pt["bank"]), []) for pt in points] for c in controllers}
    ref = {}
    for c in controllers:
        vals = [paper.point_percents(str(p.name), pt["x"]).get(c) for pt in points]
        if any(v is not None for v in vals):
            ref[c] = vals
    png, _ = robustness_curves(xs, series, str(p.xlabel), out_dir, stem=str(p.name), paper=ref or None, title=str(p.title))
    written.append(str(png))
    return written


def run_bank_protocol(cfg, out_dir: Path) -> dict:
    from bookrl import checkpoint as ckpt
    from bookrl.robot import robot_from_cfg
    from bookrl.sim.pool_cache import ScenePools

    p = cfg.protocol
    robot = robot_from_cfg(cfg.robot)
    points = select_points(p)
    runs = plan_runs(p.runs, **ckpt.env_requirements(cfg.env))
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


class SweepCollector(Callback):
    """Hydra callback of the sweep protocols: after a multirun, aggregate the jobs' protocol_summary.json
    files (one per sweep point) and draw the whole sweep's figure into the sweep dir."""

    def on_multirun_end(self, config, **kwargs):
        sweep_dir = Path(str(config.hydra.sweep.dir))
        try:
            summary = collect_sweep(config.protocol, sweep_dir)
        except (BookRLError, ValueError, OSError) as err:
            print(f"error: collecting the sweep in {sweep_dir}: {err}", file=sys.stderr)
            return
        print(json.dumps(summary), flush=True)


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


# ------------------------------------------------------------------ paired protocol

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


def _write_conditions_csv(path: Path, rows, res_a, res_b, names: tuple[str, str], levels) -> None:
    """One line per condition: its design and both controllers' outcomes."""
    a, b = names
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "id",
                "level",
                "clearance_mm",
                "slot",
                "lateral_mm",
                "yaw_deg",
                "slot_lateral_mm",
                "slot_yaw_deg",
                f"{a}_success",
                f"{a}_failure",
                f"{b}_success",
                f"{b}_failure",
                f"{a}_success_paper",
                f"{b}_success_paper",
            ]
        )
        for i, (ra, rb) in enumerate(zip(res_a, res_b)):
            w.writerow(
                [
                    i,
                    levels[int(rows["level"][i])],
                    round(float(rows["clearance_m"][i]) * 1000, 3),
                    int(rows["slot_index"][i]),
                    round(float(rows["p_lateral"][i]) * 1000, 3),
                    round(float(np.degrees(rows["p_yaw"][i])), 3),
                    round(float(rows["e_lateral"][i]) * 1000, 3),
                    round(float(np.degrees(rows["e_yaw"][i])), 3),
                    int(ra["success"]),
                    ra["failure_mode"],
                    int(rb["success"]),
                    rb["failure_mode"],
                    int(ra["success_paper"]),
                    int(rb["success_paper"]),
                ]
            )


def _table_head(names: tuple[str, str]) -> list[str]:
    a, b = names
    return [
        "level",
        "clearance_mm",
        "n",
        f"{a}_success",
        f"{a}_rate",
        f"{b}_success",
        f"{b}_rate",
        "both_succeed",
        "both_fail",
        f"{a}_only",
        f"{b}_only",
        "mcnemar_p",
    ]


def _table_lines(tables) -> list[list]:
    """One line per level, then overall (columns of _table_head)."""
    lines = []
    for name, t in list(tables["levels"].items()) + [("overall", tables["overall"])]:
        lines.append(
            [
                name,
                f"{t['clearance_mm']:g}" if "clearance_mm" in t else "-",
                t["n"],
                t["both_succeed"] + t["a_only"],
                f"{t['rate_a']:.3f}",
                t["both_succeed"] + t["b_only"],
                f"{t['rate_b']:.3f}",
                t["both_succeed"],
                t["both_fail"],
                t["a_only"],
                t["b_only"],
                f"{t['p_value']:.4g}",
            ]
        )
    return lines


def _table_md(names: tuple[str, str], tables, meta) -> str:
    """paired_table.md: the table beside the paper's discordant counts, then the per-location rates."""
    a, b = names
    o, pt = tables["overall"], paper.paired_table()
    head = _table_head(names)
    md = [
        f"# Paired protocol: {a} (A) vs {b} (B)",
        "",
        f"{meta['robot']}, {meta['control_hz']} Hz control, {meta['neighbours']} neighbours, "
        f"perceived-slot error {meta['slot_error']}, book pose {meta['book_pose']}, checkpoint {meta['checkpoint']}. "
        f"Exact two-sided McNemar on the {o['a_only'] + o['b_only']} "
        f"discordant pairs: p = {o['p_value']:.4g} (paper: {pt['b_only']} vs {pt['a_only']}, p = {pt['p_value']}).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    md += ["| " + " | ".join(str(x) for x in line) + " |" for line in _table_lines(tables)]
    md += ["", "Per shelf location (blocking factor):", "", f"| slot | n | {a} | {b} |", "|---|---|---|---|"]
    for slot, t in tables["locations"].items():
        md.append(f"| {slot} | {t['n']} | {t['rate_a']:.3f} | {t['rate_b']:.3f} |")
    return "\n".join(md) + "\n"


def _level_summaries(rows, res_a, res_b, names: tuple[str, str], levels, tables, meta) -> list[dict]:
    """One report summary per (controller, level): rate, Wilson interval, failure counts."""
    summaries = []
    for name, res in zip(names, (res_a, res_b)):
        for li, level in enumerate(levels):
            sel = [r for r, lv in zip(res, rows["level"]) if lv == li]
            if not sel:
                continue
            k = sum(r["success"] for r in sel)
            lo, hi = wilson_interval(k, len(sel))
            modes = [r["failure_mode"] for r in sel if not r["success"]]
            summaries.append(
                {
                    "protocol": "paired",
                    "controller": name,
                    "robot": meta["robot"],
                    "level": level,
                    "n": len(sel),
                    "clearance_mm": float(tables["levels"][level]["clearance_mm"]),
                    "success_rate": k / len(sel),
                    "success_rate_paper": sum(r["success_paper"] for r in sel) / len(sel),
                    "ci_low": lo,
                    "ci_high": hi,
                    "failures": {m: modes.count(m) for m in sorted(set(modes))},
                    "checkpoint": meta["checkpoint"] if name == names[1] else None,
                }
            )
    return summaries


def write_paired(out_dir: Path, rows, res_a, res_b, names: tuple[str, str], levels, tables, meta) -> dict:
    """paired_conditions.csv, paired_table.csv / .md and paired.json (the report's input) into out_dir."""
    a, b = names
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_conditions_csv(out_dir / "paired_conditions.csv", rows, res_a, res_b, names, levels)
    with open(out_dir / "paired_table.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(_table_head(names))
        w.writerows(_table_lines(tables))
    (out_dir / "paired_table.md").write_text(_table_md(names, tables, meta))
    o = tables["overall"]
    paired = {
        "protocol": "paired",
        "controller_a": a,
        "controller_b": b,
        "table": {k: o[k] for k in ("both_succeed", "both_fail", "a_only", "b_only", "p_value", "n")},
        # the same 2x2 table and McNemar test on the paper's verdict (identical with fixed neighbours)
        "table_paper": {k: tables["overall_paper"][k] for k in ("both_succeed", "both_fail", "a_only", "b_only", "p_value", "n")},
        "marginal": {lv: {a: t["rate_a"], b: t["rate_b"]} for lv, t in tables["levels"].items()},
        "levels": tables["levels"],
        "locations": tables["locations"],
        "summaries": _level_summaries(rows, res_a, res_b, names, levels, tables, meta),
        **meta,
    }
    (out_dir / "paired.json").write_text(json.dumps(paired, indent=1))
    return paired


def _paired_runs(p, env) -> tuple[str, str, dict, list[dict]]:
    """(a, b, A's one run, B's runs: one per checkpoint, none when B has no checkpoint), checked against env."""
    from bookrl import checkpoint as ckpt

    a, b = str(p.controller_a), str(p.controller_b)
    need = ckpt.env_requirements(env)
    runs_a = plan_runs([{"controller": a, "checkpoints": p.get(a, None)}], **need)
    runs_b = plan_runs([{"controller": b, "checkpoints": p.get(b, None)}], **need)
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
    a, b, run_a, runs_b = _paired_runs(p, cfg.env)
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


# ------------------------------------------------------------------ entry point


def run_protocol(cfg: DictConfig, out_dir: Path) -> dict:
    p = cfg.get("protocol", None)
    require(
        p is not None and p.get("name", None) is not None,
        f"no protocol chosen; use +protocol=NAME with NAME one of: {', '.join(PROTOCOLS)}",
    )
    if str(p.name) == "paired":
        return run_paired(cfg, out_dir)
    return run_bank_protocol(cfg, out_dir)


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard
def main(cfg: DictConfig) -> None:
    summary = run_protocol(cfg, hydra_output_dir())
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    run_main(main)
