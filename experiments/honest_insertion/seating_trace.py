"""What happens after the release in the episodes that end `incomplete_seating`.

    python experiments/honest_insertion/seating_trace.py RESULTS_CSV CHECKPOINT [--k 24] [OVERRIDE ...]

Reruns the first K conditions of `controller_3mm` that RESULTS_CSV (a `bookrl.evaluate` results.csv of the same
checkpoint) records as `incomplete_seating` (--mode: another outcome), with the same checkpoint and physics, and prints
per episode the true task state at the release and at the end (leading-face depth, yaw, pitch, height above the
hover, the tool's offset from the book's centre) and how far the book moved after the release. --contacts adds the
robot's peak push on the shelf and the neighbour books per phase; --nominal-after-release zeroes the residual once the
book is released. OVERRIDES (Hydra, e.g. `env.control.drive.wrench_limit=[15,15,50,1,1,1]`) rerun the same episodes
under a changed model or controller.
"""

from __future__ import annotations

import argparse
import csv

import numpy as np
import torch

from bookrl.banks import load
from bookrl.config import compose_config
from bookrl.episodes import run_config, run_controller
from bookrl.scenario import take
from bookrl.task.phase import PHASE_GRASPED, PHASE_POST


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("results")
    ap.add_argument("checkpoint")
    ap.add_argument("--k", type=int, default=24)
    ap.add_argument("--mode", default="incomplete_seating")
    ap.add_argument("--nominal-after-release", action="store_true", help="zero the residual once the book is released")
    ap.add_argument("--contacts", action="store_true", help="also the robot's peak push on the shelf and neighbours")
    a, overrides = ap.parse_known_args()
    if a.contacts:  # in-process scenes: their PyBullet clients are read directly
        overrides = [*overrides, "env.num_workers=0"]
    ids = [int(r["id"]) for r in csv.DictReader(open(a.results)) if r["failure_mode"] == a.mode][: a.k]
    cfg = compose_config(["+experiment=residual", f"checkpoint={a.checkpoint}", "eval.bank=controller_3mm", *overrides])
    bank, _ = load("controller_3mm", cfg.env, 7)
    rows = take(bank, np.array(ids))
    k = len(ids)
    trace: dict[int, list] = {c: [] for c in range(k)}
    shelf_push = np.zeros((k, 3))  # per episode and phase (grasped, release, after): peak robot-shelf normal force (N)

    def on_step(td, env):
        task = getattr(env, "base_env", env).task
        cond = td["condition"].reshape(-1).numpy()
        s = task.true_state
        for i in range(len(cond)):
            c = int(cond[i])
            if c < 0:
                continue
            off = s.book_pos[i] - s.tcp_pos[i]
            trace[c].append(
                (
                    int(td["episode_steps"][i, 0]),
                    float(task.phase[i]),
                    s.lead_depth[i] * 1e3,
                    np.degrees(s.yaw[i]),
                    np.degrees(s.pitch[i]),
                    s.vertical[i] * 1e3,
                    off[1] * 1e3,
                    off[2] * 1e3,
                )
            )
            if a.contacts:
                scene = task.pool.local.scenes[i]
                robot = scene.robot_body.body
                push = sum(cp[9] for cp in scene.c.getContactPoints(bodyA=robot) if cp[2] not in (robot, scene.book))
                col = int(round(2 * float(task.phase[i])))
                shelf_push[c, col] = max(shelf_push[c, col], push)

    def nominal_after_release(act, env):
        task = getattr(env, "base_env", env).task

        def wrapped(td):
            td = act(td)
            post = torch.as_tensor(task.phase > PHASE_GRASPED)
            td["action"][post] = 0.0
            return td

        return wrapped

    wrap = nominal_after_release if a.nominal_after_release else None
    res = run_controller(run_config(cfg, "residual", a.checkpoint), rows, k, mode="residual", on_step=on_step, wrap_act=wrap)
    print(
        "id   outcome              dz@start dz@rel rel_step depth@rel  yaw@rel pitch@rel"
        "   depth@end yaw@end pitch@end vert@end  tool_dy tool_dz"
    )
    moved = []
    for c, r in enumerate(res):
        t = [x for x in trace[c] if x[0] > 0]
        post = [x for x in t if x[1] >= PHASE_POST]
        rel = next((x for x in t if x[1] > PHASE_GRASPED), None)
        end = t[-1]
        if rel is None:
            print(f"{ids[c]:4d} {r['failure_mode']:20s} never released")
            continue
        moved.append(end[2] - rel[2])
        p = post[-1] if post else end
        print(
            f"{ids[c]:4d} {r['failure_mode']:20s} {t[0][7]:8.1f} {rel[7]:6.1f} {rel[0]:8d}"
            f" {rel[2]:9.1f} {rel[3]:8.2f} {rel[4]:8.2f}   {end[2]:9.1f}"
            f" {end[3]:7.2f} {end[4]:8.2f} {end[5]:8.2f}  {p[6]:7.1f} {p[7]:7.1f}"
        )
    if a.contacts:
        print("robot on the shelf and neighbours, peak normal force (N) grasped / release / after, median over these:")
        print("  " + " / ".join(f"{v:.1f}" for v in np.median(shelf_push, axis=0)), "; max", shelf_push.max(axis=0).round(1))
    succ = sum(bool(r["success"]) for r in res)
    print(f"{succ} of {k} seated now; depth gained after the release: median {np.median(moved):.1f} mm")


if __name__ == "__main__":
    main()
