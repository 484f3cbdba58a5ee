"""A rollout recorded: every chosen row run once in its own rendered scene (robot meshes, in-process scenes),
a frame every rollout.every control steps."""

from __future__ import annotations

import numpy as np
from omegaconf import open_dict

from bookrl.video.ghost import add_seated_ghost, seated_pose


def record(cfg, controller: str, checkpoint, rows: dict, ro) -> tuple[list[list[dict]], list[dict]]:
    """Run every row once (one scene each) and keep frames: per row a list of {img, t, phase, depth_mm}."""
    from bookrl.episodes import run_config, run_controller

    run_cfg = run_config(cfg, controller, checkpoint)
    with open_dict(run_cfg):
        run_cfg.env.visuals = True  # robot meshes for rendering
        run_cfg.env.num_workers = 0  # scenes in this process: the ghost body is added to them directly
    k = len(rows["index"])
    cam = dict(ro.camera)
    width, height, every = int(ro.width), int(ro.height), int(ro.every)
    frames: list[list[dict]] = [[] for _ in range(k)]
    finished = np.zeros(k, bool)
    ghosts: dict = {}
    hz = float(run_cfg.env.control_hz)

    def on_step(td, env):
        base = getattr(env, "base_env", env)
        task = base.task
        cond = td["condition"].reshape(-1).numpy()
        first = not frames[0]
        if first and bool(ro.ghost):
            for i in range(k):
                ghosts[i] = add_seated_ghost(task.pool.local.scenes[i], *seated_pose(task, i))
        done = td["done"].reshape(-1).numpy() if "done" in td.keys() else np.zeros(k, bool)
        for i in range(k):
            c = int(cond[i])
            if c < 0 or finished[c] or not (first or done[i] or int(td["episode_steps"][i, 0]) % every == 0):
                continue
            o = task.slot_origin[i]
            img = base.render(i, width=width, height=height, target=(o[0] - 0.02, o[1], o[2] + 0.12), **cam)
            frames[c].append(
                {
                    "img": img,
                    "t": int(td["episode_steps"][i, 0]) / hz,
                    "phase": float(td["phase"][i, 0]),
                    "depth_mm": float(td["metrics", "lead_depth_mm"][i, 0]),
                }
            )
            finished[c] |= bool(done[i])
        for i in np.flatnonzero(done):  # before the runner resets the scene: its snapshot has no ghost
            if ghosts.get(i) is not None:
                task.pool.local.scenes[i].c.removeBody(ghosts.pop(i))

    results = run_controller(run_cfg, rows, k, mode=controller, on_step=on_step)
    for r in results:  # the bank's row index, and the depth as the overlay shows it
        r["id"], r["lead_depth_mm"] = int(rows["index"][r["id"]]), round(r["lead_depth_mm"], 2)
    keep = ("id", "slot", "success", "failure_mode", "steps", "lead_depth_mm")
    return frames, [{key: r[key] for key in keep} for r in results]
