"""policy_meta.json: what a runtime needs around the exported network (bookrl.runtime.ResidualRuntime reads it)."""

from __future__ import annotations

from bookrl.runtime import META_FORMAT


def build_meta(cfg: dict, mode: str, frames: int | None = None, checkpoint: str | None = None, norm: tuple | None = None) -> dict:
    """policy_meta.json content from a resolved config dict (the checkpoint's own, or the CLI's).

    The controller's part (action units, release threshold and script, nominal gains, fusion rule)
    is bookrl.control.pipeline.ControllerSpec's, the spec the simulation runs and the runtime reads back.
    """
    from bookrl.control.pipeline import ControllerSpec
    from bookrl.task import observation as O
    from bookrl.task.book_pose import book_pose_of

    env, robot = cfg["env"], cfg["robot"]
    c = env["control"]
    tip = robot.get("fingertip_ahead_m")
    spec = ControllerSpec.from_cfg(env, dict(cfg.get("nominal") or {}), mode, tip).to_meta()
    meta = {
        "format": META_FORMAT,
        "controller_mode": mode,
        "robot": str(robot["name"]),
        "frames_trained": None if frames is None else int(frames),
        "checkpoint": checkpoint,
        "observation": {
            "dim": O.OBS_DIM,
            "names": list(O.OBS_NAMES),
            "clip": O.OBS_CLIP,
            "scales": list(O.OBS_SCALES),
            "scale_units": list(O.OBS_SCALE_UNITS),
            "frame": "perceived slot frame: x from the shelf mouth toward the back, y along the row, z up",
            # env.observation.book_pose of training: true (a book pose per step) | from_tcp (TCP + grasp transform)
            "book_pose": book_pose_of(env),
        },
        "action": spec["action"],
        "per_step_limits": {
            **spec["per_step_limits"],
            "max_lead_m": float(c["max_lead_m"]),
            "max_lead_deg": float(c["max_lead_deg"]),
        },
        "rates": {"control_hz": int(env["control_hz"]), "physics_hz": int(env["physics_hz"])},
        "release": spec["release"],
        "nominal": spec["nominal"],
        "seat_depth_m": float(env["seat_depth_m"]),
        "gripper": {"finger_max_m": float(robot["finger_max_m"]), "opening": "sum of both finger positions / (2 * finger_max_m)"},
        "book_size_m": [float(env["book"]["depth_m"]), float(env["book"]["thickness_m"]), float(env["book"]["height_m"])],
    }
    if norm is not None:
        meta["normalisation"] = {
            "inside_policy": True,
            "mean": [float(v) for v in norm[0]],
            "std": [float(v) for v in norm[1]],
            "clip": float(norm[2]),
        }
    return meta
