"""Evaluation of a controller on a frozen scenario bank, one episode per condition, and its results.

    summary = evaluate(cfg, out_dir)   # results.csv (one row per condition) + summary.json in out_dir

scenario_rows picks the conditions of cfg.eval; summarise and write_results are the summary and the
results.csv that evaluation, protocols and reports share (python -m bookrl.evaluate is the command);
first_rows_summary re-summarises the first rows of a protocol's results as an evaluation of them.
"""

from __future__ import annotations

import csv
import json
import time

import numpy as np
from omegaconf import DictConfig

from bookrl import banks
from bookrl import checkpoint as ckpt
from bookrl.analysis.labels import CONTACT_SUMMARY
from bookrl.control.pipeline import RELEASED_BY_CEILING, RELEASED_BY_STUCK_RULE
from bookrl.episodes import RESULT_FIELDS, policy_checkpoint, run_controller
from bookrl.errors import positive_int, require
from bookrl.numerics import vector_isa
from bookrl.scenario import sample_scenarios, take
from bookrl.task.success import FAILURE_MODES


def scenario_rows(cfg, dof: int):
    """(rows, bank name, clearance_mm, perturbation_scale) for cfg.eval."""
    name = str(cfg.eval.bank)
    if name == "sampled":
        n = positive_int(cfg.eval.n if cfg.eval.n is not None else 100, "eval.n")
        rows = sample_scenarios(
            cfg.env, int(cfg.seed), n, float(cfg.env.clearance_mm) / 1000.0, float(cfg.env.perturbation_scale), "broad", dof
        )
        return rows, name, float(cfg.env.clearance_mm), float(cfg.env.perturbation_scale)
    rows, recipe = banks.load(name, cfg.env, dof)
    if cfg.eval.n is not None:
        k = positive_int(cfg.eval.n, "eval.n")
        require(k <= recipe["n"], f"eval.n={k} exceeds bank '{name}' size {recipe['n']}")
        rows = take(rows, slice(0, k))
    return rows, name, recipe["clearance_mm"], recipe["perturbation_scale"]


# the keys of setting(cfg)
SETTING_KEYS = (
    "neighbours",
    "control_hz",
    "forward_gate",
    "release_floor",
    "stuck_release",
    "release_ceiling",
    "release_at_rest",
    "settle_s",
    "hover_mm",
    "substep_ramp",
    "gravity_compensation",
    "wrench_limit",
    "release_action",
)


def setting(cfg) -> dict:
    """What else a results row depends on besides the bank and robot (the report keeps rows that differ apart)."""
    return {
        "neighbours": str(cfg.env.neighbours),
        "control_hz": int(cfg.env.control_hz),
        "forward_gate": bool(cfg.env.control.forward_gate),
        "release_floor": bool(cfg.env.control.release_floor),
        "stuck_release": bool(cfg.env.control.stuck_release.enabled),
        "release_ceiling": bool(cfg.env.control.release_ceiling.enabled),
        "release_at_rest": bool(cfg.env.control.release_at_rest),
        "settle_s": float(cfg.env.grasp.settle_s),
        "hover_mm": round(float(cfg.env.grasp.hover_m) * 1000.0, 3),
        "substep_ramp": bool(cfg.env.control.drive.substep_ramp),
        "gravity_compensation": bool(cfg.env.control.drive.gravity_compensation),
        # [Fx, Fy, Fz (N), Mx, My, Mz (N m)] of the servo's torque caps; None: the vendor limits
        "wrench_limit": None if (w := cfg.env.control.drive.wrench_limit) is None else [float(x) for x in w],
        "release_action": str(cfg.eval.release_action),  # the policy's release column: deterministic | sampled
    }


def summarise(results, controller, robot, bank, clearance_mm, scale, wall_s, results_path, env_setting=None) -> dict:
    modes = [r["failure_mode"] for r in results]
    failures = {m: modes.count(m) for m in FAILURE_MODES[1:] if modes.count(m)}
    n = len(results)
    return {
        "controller": controller,
        "robot": robot,
        "bank": bank,
        "n": n,
        "clearance_mm": float(clearance_mm),
        "perturbation_scale": float(scale),
        **(env_setting or {}),
        # the task's verdict (bookrl.task.verdict): the paper's criteria, the book never deeper than
        # env.success.max_overlap_mm into the shelf (`penetrated` otherwise), the final gap with movable neighbours
        "success_rate": sum(r["success"] for r in results) / max(n, 1),
        # the paper's criteria alone, against the original slot
        "success_rate_paper": sum(r["success_paper"] for r in results) / max(n, 1),
        "failures": failures,
        # episodes whose release the stuck rule made (env.control.stuck_release; None: rows written before it)
        "stuck_releases": stuck_releases(results),
        # ... and the release ceiling (env.control.release_ceiling)
        "ceiling_releases": rule_releases(results, RELEASED_BY_CEILING),
        # rows without a field (results.csv written before it existed) summarise to None, like unmeasured ones
        **{key: distribution([r.get(field, float("nan")) for r in results]) for key, (field, _) in CONTACT_SUMMARY.items()},
        # the deepest lateral overlap over the task's successes alone (None: no success, or not measured)
        "overlap_mm_successes": distribution([r.get("lateral_overlap_mm", float("nan")) for r in results if r["success"]]),
        "wall_s": round(float(wall_s), 2),
        "cpu_isa": vector_isa(),  # per-episode results reproduce only on this vector ISA (bookrl.numerics)
        "results_path": _display_path(results_path),
    }


def stuck_releases(results) -> int | None:
    """How many of these rows the stuck rule released; None if a row predates the field."""
    return rule_releases(results, RELEASED_BY_STUCK_RULE)


def rule_releases(results, code: float) -> int | None:
    """How many of these rows a controller rule released (their `released_stuck` equals the rule's code,
    bookrl.control.pipeline.RELEASED_BY_*); None if a row predates the field."""
    flags = [r.get("released_stuck") for r in results]
    return None if any(f is None for f in flags) else int(sum(abs(float(f) - code) < 0.5 for f in flags))


def distribution(values) -> dict | None:
    """median / p90 / max of per-episode values (None when they were not measured)."""
    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0 or not np.all(np.isfinite(v)):
        return None
    return {
        "median": round(float(np.median(v)), 3),
        "p90": round(float(np.percentile(v, 90)), 3),
        "max": round(float(v.max()), 3),
    }


def _display_path(path) -> str:
    """Relative to the working directory when below it (no machine paths in shared summaries)."""
    import os

    rel = os.path.relpath(path)
    return str(path) if rel.startswith("..") else rel


def write_results(path, results):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=RESULT_FIELDS)
        w.writeheader()
        for r in results:
            w.writerow({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items() if k in RESULT_FIELDS})


_BOOL_FIELDS = ("success", "success_paper")
_INT_FIELDS = ("id", "slot", "steps")


def read_results(path) -> list[dict]:
    """The rows write_results wrote, typed again (floats as written: 4 decimals)."""
    out = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            r = {}
            for k, v in row.items():
                if k in _BOOL_FIELDS:
                    r[k] = v == "True"
                elif k in _INT_FIELDS:
                    r[k] = int(v)
                elif k == "failure_mode":
                    r[k] = v
                else:
                    r[k] = float(v)
            out.append(r)
    return out


def first_rows_summary(entry: dict, n: int) -> tuple[dict, list[dict]]:
    """(summary.json, results) of `bookrl.evaluate ... eval.bank=B eval.n=n` for one run of a protocol on bank B
    (an entry of its protocol_summary.json), from that run's results instead of a second run: a bank row's
    outcome depends on the row alone (tests/test_env.py), so the first n rows of a longer run are an n-row run.
    Contact distributions come from the CSV's 4-decimal values."""
    results = read_results(entry["results_path"])
    first = sorted((r for r in results if r["id"] < n), key=lambda r: r["id"])
    require(
        [r["id"] for r in first] == list(range(n)),
        f"{entry['results_path']}: has {len(first)} of the first {n} rows of bank '{entry['bank']}' (run n={entry['n']})",
    )
    setting_keys = {k: entry[k] for k in SETTING_KEYS if k in entry}
    s = summarise(
        first,
        entry["controller"],
        entry["robot"],
        entry["bank"],
        entry["clearance_mm"],
        entry["perturbation_scale"],
        0.0,
        entry["results_path"],
        setting_keys,
    )
    if entry.get("checkpoint") is not None:  # as evaluate() records a policy's origin
        s.update({k: entry.get(k) for k in ("checkpoint", "seed", "train_frames", "fine_tuned")})
    return {"protocol": "evaluate", **s, "derived_from": f"{entry['protocol']}: {entry['results_path']}"}, first


def evaluate(cfg: DictConfig, out_dir) -> dict:
    from bookrl.robot import robot_from_cfg

    robot = robot_from_cfg(cfg.robot)
    rows, bank, clearance_mm, scale = scenario_rows(cfg, robot.dof)
    total = len(rows["index"])
    num_envs = min(positive_int(cfg.env.num_envs, "env.num_envs"), total)
    data = policy_checkpoint(cfg)  # read and checked before any scene is built
    t0 = time.time()
    results = run_controller(cfg, rows, num_envs, progress=bool(cfg.eval.progress), data=data)
    wall = time.time() - t0
    out_dir.mkdir(parents=True, exist_ok=True)
    results_path = out_dir / "results.csv"
    write_results(results_path, results)
    summary = summarise(
        results, str(cfg.controller.mode), robot.name, bank, clearance_mm, scale, wall, results_path, setting(cfg)
    )
    if data is not None:
        from bookrl.binding import check_binding

        summary.update(checkpoint=str(cfg.checkpoint), **ckpt.origin(data), policy_sha256=ckpt.identity(data))
        transfer = check_binding(data, cfg.checkpoint, cfg)
        if transfer:  # a deliberate transfer=[...]: what ran differs from what the policy was trained with
            summary["transfer"] = transfer
    (out_dir / "summary.json").write_text(json.dumps({"protocol": "evaluate", **summary}, indent=1))
    return summary
