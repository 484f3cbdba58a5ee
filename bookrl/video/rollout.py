"""The rollout command's work: check the options, record each controller on the chosen rows of eval.bank, write
one video per row and controller (or one side by side) and the key-frame figures; returns what it wrote."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from bookrl.analysis.labels import controller_label
from bookrl.errors import require
from bookrl.scenario import take
from bookrl.video.overlay import overlay_frames, side_by_side
from bookrl.video.recording import record
from bookrl.video.writers import VIDEO_FORMATS, keyframe_figure, write_video


def _chosen_ids(ro, bank: str, total: int) -> list[int]:
    ids = [int(i) for i in (ro.ids if not isinstance(ro.ids, (int, str)) else [ro.ids])]
    require(len(ids) > 0, "rollout.ids is empty")
    for i in ids:
        require(
            0 <= i < total,
            f"rollout.ids: condition {i} not among the {total} conditions of bank '{bank}' here (ids 0 to {total - 1})",
        )
    return ids


def rollout(cfg: DictConfig, out_dir: Path) -> dict:
    from bookrl.evaluation import scenario_rows
    from bookrl.robot import robot_from_cfg

    ro = cfg.rollout
    fmt = str(ro.format)
    require(fmt in VIDEO_FORMATS, f"rollout.format={fmt} unknown; allowed: {', '.join(VIDEO_FORMATS)}")
    for key in ("every", "width", "height"):
        require(int(ro[key]) > 0, f"rollout.{key}={ro[key]} not allowed; must be a positive integer")
    robot = robot_from_cfg(cfg.robot)
    rows, bank, _, _ = scenario_rows(cfg, robot.dof)
    ids = _chosen_ids(ro, bank, len(rows["index"]))
    sel = take(rows, np.asarray(ids))
    mode = str(cfg.controller.mode)
    from bookrl.episodes import policy_checkpoint

    policy_checkpoint(cfg)  # a checkpoint where none is loaded, or one bound to another robot or rate: before any scene
    paired = bool(ro.side_by_side) or bool(ro.keyframes)
    if paired:
        require(
            mode != "nominal",
            "rollout.side_by_side / rollout.keyframes compare nominal with a learned "
            "controller: use +experiment=residual checkpoint=PATH",
        )
    controllers = ["nominal", mode] if paired else [mode]
    recorded = {}
    for c in controllers:
        recorded[c] = record(cfg, c, None if c == "nominal" else cfg.checkpoint, sel, ro)
    out_dir.mkdir(parents=True, exist_ok=True)
    hz = float(cfg.env.control_hz)
    fps = hz / int(ro.every)
    hold = int(round(float(ro.hold_s) * fps))
    ext = "gif" if fmt == "gif" else "mp4"
    videos, keyframes = [], []
    for j, idx in enumerate(ids):
        clips = {
            c: overlay_frames(recorded[c][0][j], controller_label(c), recorded[c][1][j], hold, bool(ro.overlay))
            for c in controllers
        }
        if bool(ro.side_by_side):
            path = out_dir / f"rollout_{bank}_{idx}_nominal_vs_{mode}.{ext}"
            videos.append(str(write_video(path, side_by_side(clips["nominal"], clips[mode]), fps, fmt)))
        else:
            for c in controllers:
                path = out_dir / f"rollout_{bank}_{idx}_{c}.{ext}"
                videos.append(str(write_video(path, clips[c], fps, fmt)))
        if bool(ro.keyframes):
            fa, ra = recorded["nominal"][0][j], recorded["nominal"][1][j]
            fb, rb = recorded[mode][0][j], recorded[mode][1][j]
            keyframes.append(str(keyframe_figure(out_dir, idx, fa, ra, fb, rb, ("nominal", mode), ro.num_keyframes)))
    return {
        "bank": bank,
        "ids": ids,
        "robot": robot.name,
        "out_dir": str(out_dir),
        "fps": fps,
        "videos": videos,
        "keyframes": keyframes,
        "results": {c: recorded[c][1] for c in controllers},
    }
