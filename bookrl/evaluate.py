"""Evaluate a controller on a frozen scenario bank: one episode per condition.

    python -m bookrl.evaluate +experiment=nominal eval.bank=controller_3mm
    python -m bookrl.evaluate +experiment=residual checkpoint=PATH eval.bank=controller_3mm eval.n=500

Writes results.csv (one row per condition) and summary.json into the Hydra run dir and prints, as
its last line, one JSON object with the headline numbers.
"""
from __future__ import annotations

import csv
import json
import sys
import time

import hydra
import numpy as np
import torch
from omegaconf import DictConfig

from bookrl import banks
from bookrl.cli import run_main, hydra_output_dir, make_env, positive_int
from bookrl.errors import cli_guard, require
from bookrl.scenario import sample_scenarios, take
from bookrl.task.success import FAILURE_MODES

RESULT_FIELDS = ("id", "slot", "success", "failure_mode", "steps", "lead_depth_mm", "rear_depth_mm", "lateral_mm",
                 "vertical_mm", "yaw_deg", "upright", "release_depth_mm", "neighbour_disp_mm",
                 "lateral_overlap_mm", "vertical_overlap_mm", "peak_force_n")


def scenario_rows(cfg, dof: int):
    """(rows, bank name, clearance_mm, perturbation_scale) for cfg.eval."""
    name = str(cfg.eval.bank)
    if name == "sampled":
        n = positive_int(cfg.eval.n if cfg.eval.n is not None else 100, "eval.n")
        rows = sample_scenarios(cfg.env, int(cfg.seed), n, float(cfg.env.clearance_mm) / 1000.0,
                                float(cfg.env.perturbation_scale), "broad", dof)
        return rows, name, float(cfg.env.clearance_mm), float(cfg.env.perturbation_scale)
    rows, recipe = banks.load(name, cfg.env, dof)
    if cfg.eval.n is not None:
        k = positive_int(cfg.eval.n, "eval.n")
        require(k <= recipe["n"], f"eval.n={k} exceeds bank '{name}' size {recipe['n']}")
        rows = take(rows, slice(0, k))
    return rows, name, recipe["clearance_mm"], recipe["perturbation_scale"]


def run_episodes(env, act, rows: dict, progress: bool = False, on_step=None) -> list[dict]:
    """Run every row of `rows` once on `env` (N scenes); returns one result dict per row, in row order.

    Rows are fed to scenes as they free up; a row's outcome depends only on the row (each reset
    restores a pristine scene), so the assignment order does not change results.
    """
    from torchrl.envs.utils import step_mdp

    base = getattr(env, "base_env", env)   # a TransformedEnv (normalised observations) or the env itself
    task = base.task
    total = len(rows["index"])
    n = task.n
    cursor = 0
    assigned = np.full(n, -1)
    results: list[dict | None] = [None] * total

    def source(k):
        nonlocal cursor
        take_idx = np.arange(cursor, cursor + k)
        cursor += k
        valid = take_idx < total
        # Past the end: rerun row 0 in the idle scenes and ignore the outcome (keeps the batch full).
        return take(rows, np.where(valid, take_idx, 0)), np.where(valid, take_idx, -1)

    def feed(k):
        picked, ids = source(k)
        feed.ids = ids
        return picked

    base.row_source = feed
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="conditions", file=sys.stderr, dynamic_ncols=True)
    td = env.reset()
    assigned[:] = feed.ids
    done_count = 0
    while done_count < total:
        with torch.no_grad():
            td = act(td)
        td = env.step(td)
        nxt = td["next"]
        if on_step is not None:
            on_step(td, assigned)
        done = nxt["done"].reshape(n).numpy()
        if done.any():
            errors = task.final_errors()
            modes = nxt["failure_mode"].reshape(n).numpy()
            steps = nxt["episode_steps"].reshape(n).numpy()
            for i in np.flatnonzero(done):
                if assigned[i] < 0:
                    continue
                row = int(assigned[i])
                results[row] = {
                    "id": row, "slot": int(task.slot_index[i]), "success": bool(modes[i] == 0),
                    "failure_mode": FAILURE_MODES[int(modes[i])], "steps": int(steps[i]),
                    **{k: float(v[i]) for k, v in errors.items()},
                }
                done_count += 1
                if bar is not None:
                    bar.update(1)
        td = step_mdp(td)
        if done.any():
            td["_reset"] = torch.as_tensor(done).reshape(n, 1)
            td = env.reset(td)
            assigned[done] = feed.ids
    if bar is not None:
        bar.close()
    base.row_source = None
    return results


def make_actor(cfg, env):
    """(act, transform): act is td -> td with "action" set, for the configured controller and
    eval.policy; transform is the checkpoint's frozen observation normaliser (or None)."""
    mode = str(cfg.controller.mode)
    n = env.task.n
    policy = str(cfg.eval.policy)
    if mode == "nominal" or policy == "zero":
        zeros = torch.zeros(n, 6)
        return (lambda td: td.set("action", zeros.clone())), None
    if policy == "random":
        gen = torch.Generator().manual_seed(int(cfg.seed))
        return (lambda td: td.set("action", torch.rand(n, 6, generator=gen) * 2 - 1)), None
    require(policy == "checkpoint", f"eval.policy '{policy}' unknown; allowed: checkpoint, zero, random")
    require(cfg.checkpoint is not None,
            f"controller '{mode}' needs checkpoint=PATH (or eval.policy=zero|random for an untrained policy)")
    from bookrl.checkpoint import load_policy

    return load_policy(str(cfg.checkpoint), cfg, env)


def summarise(results, controller, robot, bank, clearance_mm, scale, wall_s, results_path) -> dict:
    modes = [r["failure_mode"] for r in results]
    failures = {m: modes.count(m) for m in FAILURE_MODES[1:] if modes.count(m)}
    n = len(results)
    return {
        "controller": controller, "robot": robot, "bank": bank, "n": n,
        "clearance_mm": float(clearance_mm), "perturbation_scale": float(scale),
        "success_rate": sum(r["success"] for r in results) / max(n, 1),
        # successes whose book never sank deeper than the fidelity bound into a neighbour (None: not measured)
        "success_rate_within_overlap": _within_overlap(results, n),
        "failures": failures,
        **{key: distribution([r[field] for r in results]) for key, field in CONTACT_SUMMARY.items()},
        "wall_s": round(float(wall_s), 2), "results_path": _display_path(results_path),
    }


FIDELITY_MAX_OVERLAP_MM = 0.5   # deepest lateral overlap a success may have and still count as physical


def _within_overlap(results, n):
    overlaps = [r.get("lateral_overlap_mm", float("nan")) for r in results]
    if not results or not np.all(np.isfinite(overlaps)):
        return None
    return sum(r["success"] and o <= FIDELITY_MAX_OVERLAP_MM for r, o in zip(results, overlaps)) / n


# summary key -> results field: per-episode contact maxima, summarised over the run
CONTACT_SUMMARY = {"overlap_mm": "lateral_overlap_mm", "vertical_overlap_mm": "vertical_overlap_mm",
                   "peak_force_n": "peak_force_n"}


def distribution(values) -> dict | None:
    """median / p90 / max of per-episode values (None when they were not measured)."""
    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0 or not np.all(np.isfinite(v)):
        return None
    return {"median": round(float(np.median(v)), 3), "p90": round(float(np.percentile(v, 90)), 3),
            "max": round(float(v.max()), 3)}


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


def evaluate(cfg: DictConfig, out_dir) -> dict:
    from bookrl.robot import robot_from_cfg

    robot = robot_from_cfg(cfg.robot)
    rows, bank, clearance_mm, scale = scenario_rows(cfg, robot.dof)
    total = len(rows["index"])
    num_envs = min(positive_int(cfg.env.num_envs, "env.num_envs"), total)
    t0 = time.time()
    env = make_env(cfg, num_envs=num_envs)
    try:
        act, transform = make_actor(cfg, env)
        if transform is not None:
            from torchrl.envs import TransformedEnv

            env = TransformedEnv(env, transform)
        results = run_episodes(env, act, rows, progress=bool(cfg.eval.progress))
    finally:
        env.close()
    wall = time.time() - t0
    out_dir.mkdir(parents=True, exist_ok=True)
    results_path = out_dir / "results.csv"
    write_results(results_path, results)
    summary = summarise(results, str(cfg.controller.mode), robot.name, bank, clearance_mm, scale, wall, results_path)
    (out_dir / "summary.json").write_text(json.dumps({"protocol": "evaluate", **summary}, indent=1))
    return summary


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard
def main(cfg: DictConfig) -> None:
    summary = evaluate(cfg, hydra_output_dir())
    print(json.dumps(summary))


if __name__ == "__main__":
    run_main(main)
