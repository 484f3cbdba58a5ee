"""When does the book slide in the hand? Per-step in-hand slip and insertion depth of chosen conditions of a bank.

    python tools/slip_trace.py --bank deploy_xarm7_3mm --ids 11,44,88 [--checkpoint PATH] [--every 5] [overrides...]
    python tools/slip_trace.py --ids 11,44 --push 1,0,0,0,0,0 --push-steps 10      # a scripted residual

Runs the conditions once (nominal, the residual of --checkpoint, or the nominal plus the constant residual --push,
in action units, for the first --push-steps control steps and zero after) and prints, per condition, its outcome and
every --every-th control step's in-hand slip (mm, bookrl.task.slip: the book centre's
displacement in the TCP frame since the start; 0 after release), leading-face depth (mm, negative before the
slot's mouth; the base board's front edge is env.shelf.base_board_overhang_m before it) and the height of the
book's lowest corner above the base board's top (mm; negative: below it, so in front of the board's edge it can
catch that edge). Default overrides: +experiment=deployment. The grasp is lost past env.fault.drop_slip_m.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from bookrl import banks
from bookrl.cli import cli_guard
from bookrl.config import compose_config
from bookrl.episodes import run_config, run_controller, run_episodes
from bookrl.errors import require
from bookrl.factory import make_env
from bookrl.robot import robot_from_cfg
from bookrl.scenario import take
from bookrl.task.disturbance import lowest_corner_z


def scripted_residual(env, push, steps: int):
    """act for run_episodes on env: the residual `push` (6 action units) during each episode's first `steps` steps."""
    import torch

    def act(td):
        early = env.task.steps < steps
        return td.set("action", torch.as_tensor(np.where(early[:, None], push[None, :], 0.0), dtype=torch.float32))

    return act


def trace(cfg, bank: str, ids: list[int], checkpoint: str | None, push=None, push_steps: int = 0):
    """(results, per condition an array (steps, 3) of slip, lead depth and lowest-corner height, mm, after each
    step)."""
    rows, recipe = banks.load(bank, cfg.env, robot_from_cfg(cfg.robot).dof)
    bad = [i for i in ids if not 0 <= i < recipe["n"]]
    require(not bad, f"--ids {bad} not in bank '{bank}' (conditions 0-{recipe['n'] - 1})")
    steps: list[list] = [[] for _ in ids]

    def record(td, env):
        task = env.base_env.task if hasattr(env, "base_env") else env.task
        low = lowest_corner_z(task.true_state, task.book_size)
        for k in range(len(ids)):
            steps[k].append((task.slip.now[k] * 1000.0, task.true_state.lead_depth[k] * 1000.0, low[k] * 1000.0))

    rows = take(rows, np.asarray(ids))
    if push is None:
        run_cfg = run_config(cfg, "residual" if checkpoint else "nominal", checkpoint)
        results = run_controller(run_cfg, rows, len(ids), on_step=record)
    else:
        env = make_env(run_config(cfg, "residual", None), num_envs=len(ids), mode="residual")
        try:
            results = run_episodes(env, scripted_residual(env, push, push_steps), rows, on_step=record)
        finally:
            env.close()
    return results, [np.asarray(s[: r["steps"] + 1]) for s, r in zip(steps, results)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bank", default="deploy_xarm7_3mm")
    ap.add_argument("--ids", required=True, help="comma-separated condition indices of the bank")
    ap.add_argument("--checkpoint", default=None, help="a residual checkpoint (default: the nominal controller)")
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--push", default=None, help="a scripted residual: 6 comma-separated action units (x,y,z,yaw,pitch,a_g)")
    ap.add_argument("--push-steps", type=int, default=10, help="control steps the --push residual lasts")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args(argv)
    try:
        ids = [int(x) for x in a.ids.split(",")]
    except ValueError:
        require(False, f"--ids={a.ids!r} not allowed; give comma-separated integers, e.g. 11,44")
    require(a.every > 0, f"--every={a.every} not allowed; must be a positive integer")
    push = None
    if a.push is not None:
        require(a.checkpoint is None, "--push and --checkpoint: give one (a scripted residual or a trained one)")
        try:
            push = np.array([float(x) for x in a.push.split(",")])
        except ValueError:
            push = np.zeros(0)
        require(push.shape == (6,), f"--push={a.push!r} not allowed; give 6 comma-separated numbers, e.g. 1,0,0,0,0,0")
    cfg = compose_config(a.overrides or ["+experiment=deployment"])
    results, traces = trace(cfg, a.bank, ids, a.checkpoint, push, a.push_steps)
    for i, r, t in zip(ids, results, traces):
        print(f"{a.bank} #{i}: {r['failure_mode']} after {r['steps']} steps; largest slip {r['max_slip_mm']:.1f} mm")
        print("  slip mm : " + " ".join(f"{x:.1f}" for x in t[:: a.every, 0]))
        print("  depth mm: " + " ".join(f"{x:.0f}" for x in t[:: a.every, 1]))
        print("  lowest corner above the board mm: " + " ".join(f"{x:.1f}" for x in t[:: a.every, 2]))
    return 0


if __name__ == "__main__":
    sys.exit(cli_guard(main)())  # a BookRLError (an unknown bank, bad --ids): one line on stderr, exit code 2
