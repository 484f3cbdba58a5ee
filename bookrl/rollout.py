"""Rollout videos (MP4 / GIF) and matched key frames of chosen conditions of a frozen bank.

    python -m bookrl.rollout +experiment=nominal
    python -m bookrl.rollout +experiment=residual checkpoint=PATH rollout.ids=[0,1]
    python -m bookrl.rollout +experiment=residual checkpoint=PATH rollout.side_by_side=true rollout.keyframes=true
    python -m bookrl.rollout +experiment=nominal rollout.format=gif eval.bank=deploy_3p84mm rollout.ids=[3]

Options live in conf/rollout/default.yaml (composed automatically as +rollout=default). Each chosen row
of `eval.bank` is run once per controller in its own scene (robot meshes loaded: env.visuals=true,
in-process scenes) with a frame every `rollout.every` control steps and a text overlay (controller,
time, phase, insertion depth, outcome). Files go into the Hydra run dir; the last stdout line is one
JSON object naming them and the episodes' outcomes.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig, open_dict

from bookrl.analysis.labels import controller_label
from bookrl.cli import cli_guard, hydra_output_dir, run_main
from bookrl.command_config import ROLLOUT_FORMATS as FORMATS
from bookrl.errors import require
from bookrl.scenario import take
from bookrl.task.phase import PHASE_NAMES

# ------------------------------------------------------------------ scene extras


def add_seated_ghost(scene, centre, half, edge_m: float = 0.0015, rgba=(0.1, 0.85, 0.2, 1.0)) -> int:
    """A visual-only wire box (12 thin edges) where the seated book belongs; no collision shape."""
    import pybullet as p

    hx, hy, hz = (float(h) for h in half)
    r = edge_m
    halves, frames = [], []
    for sy in (-1, 1):
        for sz in (-1, 1):
            halves.append([hx, r, r])
            frames.append([0.0, sy * hy, sz * hz])
    for sx in (-1, 1):
        for sz in (-1, 1):
            halves.append([r, hy, r])
            frames.append([sx * hx, 0.0, sz * hz])
    for sx in (-1, 1):
        for sy in (-1, 1):
            halves.append([r, r, hz])
            frames.append([sx * hx, sy * hy, 0.0])
    c = scene.c
    vis = c.createVisualShapeArray(
        shapeTypes=[p.GEOM_BOX] * 12, halfExtents=halves, visualFramePositions=frames, rgbaColors=[list(rgba)] * 12
    )
    return c.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=vis, basePosition=[float(v) for v in centre]
    )


def seated_pose(task, i: int):
    """Centre and half extents of the target book seated in the true slot (slot frame = world axes)."""
    size = task.book_size[i]
    o = task.slot_origin[i]
    centre = (o[0] + task.seat_depth[i] - size[0] / 2, o[1], o[2] + size[2] / 2)
    return centre, size / 2


# ------------------------------------------------------------------ overlay


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def annotate(frame: np.ndarray, lines: list[str], outcome: tuple[str, bool] | None = None) -> np.ndarray:
    """Text lines in a translucent box at the top left; the outcome in green / red at the bottom."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame).convert("RGBA")
    layer = Image.new("RGBA", img.size, (0, 0, 0, 0))
    d = ImageDraw.Draw(layer)
    size = max(9, img.size[1] // 22)
    font = _font(size)
    pad, step = 3, size + 2
    if lines:
        width = max(d.textlength(t, font=font) for t in lines)
        d.rectangle([0, 0, width + 2 * pad, len(lines) * step + 2 * pad], fill=(0, 0, 0, 140))
        for k, t in enumerate(lines):
            d.text((pad, pad + k * step), t, fill=(255, 255, 255, 255), font=font)
    if outcome is not None:
        text, ok = outcome
        big = _font(int(size * 1.4))
        w = d.textlength(text, font=big)
        y = img.size[1] - int(size * 1.4) - 3 * pad
        d.rectangle([0, y - pad, w + 2 * pad, img.size[1]], fill=(0, 110, 0, 200) if ok else (150, 0, 0, 200))
        d.text((pad, y), text, fill=(255, 255, 255, 255), font=big)
    return np.asarray(Image.alpha_composite(img, layer).convert("RGB"))


def outcome_text(result: dict) -> tuple[str, bool]:
    ok = bool(result["success"])
    return ("SUCCESS" if ok else f"FAIL: {result['failure_mode']}"), ok


# ------------------------------------------------------------------ recording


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


def overlay_frames(frames: list[dict], label: str, result: dict, hold: int, overlay: bool) -> list[np.ndarray]:
    out = []
    for f in frames:
        lines = [
            f"{label}  t = {f['t']:.2f} s",
            f"phase {f['phase']:g}: {PHASE_NAMES.get(f['phase'], '?')}",
            f"insertion depth {f['depth_mm']:.1f} mm",
        ]
        out.append(annotate(f["img"], lines) if overlay else f["img"])
    last = frames[-1]
    final = out[-1]
    if overlay:
        final = annotate(
            last["img"],
            [
                f"{label}  t = {last['t']:.2f} s",
                f"phase {last['phase']:g}: {PHASE_NAMES.get(last['phase'], '?')}",
                f"insertion depth {last['depth_mm']:.1f} mm",
            ],
            outcome_text(result),
        )
    out[-1] = final
    out.extend([final] * hold)
    return out


def side_by_side(a: list[np.ndarray], b: list[np.ndarray]) -> list[np.ndarray]:
    n = max(len(a), len(b))
    pad = lambda s: s + [s[-1]] * (n - len(s))  # noqa: E731  (the shorter episode holds its last frame)
    return [np.concatenate([x, y], axis=1) for x, y in zip(pad(a), pad(b))]


def write_video(path: Path, frames: list[np.ndarray], fps: float, fmt: str) -> Path:
    import imageio.v2 as imageio

    if fmt == "gif":
        import imageio.v3 as iio

        iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
        return path
    h, w = frames[0].shape[:2]
    ph, pw = h % 2, w % 2  # H.264 (yuv420p) needs even sizes
    if ph or pw:
        frames = [np.pad(f, ((0, ph), (0, pw), (0, 0)), mode="edge") for f in frames]
    with imageio.get_writer(
        path,
        format="FFMPEG",
        mode="I",
        fps=fps,
        codec="libx264",
        macro_block_size=1,
        pixelformat="yuv420p",
        ffmpeg_log_level="error",
    ) as writer:
        for f in frames:
            writer.append_data(f)
    return path


def keyframe_figure(out_dir: Path, idx: int, fa, ra, fb, rb, names, num: int):
    """Matched key frames: both rows at the same times, from the start to the end of the longer episode."""
    from bookrl.analysis.keyframes import qualitative_sequence

    t_end = max(fa[-1]["t"], fb[-1]["t"])
    times = np.linspace(0.0, t_end, max(2, int(num)))

    def pick(frames, result):
        imgs, labels = [], []
        ts = np.array([f["t"] for f in frames])
        for t in times:
            j = int(np.argmin(np.abs(ts - min(t, ts[-1]))))
            f = frames[j]
            lab = f"t={f['t']:.1f}s, {f['depth_mm']:.0f} mm"
            if j == len(frames) - 1:
                lab += f"\n{outcome_text(result)[0]}"
            else:
                lab += f"\n{PHASE_NAMES.get(f['phase'], '?')}"
            imgs.append(f["img"])
            labels.append(lab)
        return imgs, labels

    ia, la = pick(fa, ra)
    ib, lb = pick(fb, rb)
    png, _ = qualitative_sequence(
        ia, ib, la, lb, out_dir, stem=f"keyframes_{idx}", row_titles=(controller_label(names[0]), controller_label(names[1]))
    )
    return png


# ------------------------------------------------------------------ command


def _chosen_ids(ro, bank: str, total: int) -> list[int]:
    ids = [int(i) for i in (ro.ids if not isinstance(ro.ids, (int, str)) else [ro.ids])]
    require(len(ids) > 0, "rollout.ids is empty")
    for i in ids:
        require(0 <= i < total, f"rollout.ids: condition {i} not in bank '{bank}' (0..{total - 1})")
    return ids


def rollout(cfg: DictConfig, out_dir: Path) -> dict:
    from bookrl.evaluation import scenario_rows
    from bookrl.robot import robot_from_cfg

    ro = cfg.rollout
    fmt = str(ro.format)
    require(fmt in FORMATS, f"rollout.format={fmt} unknown; allowed: {', '.join(FORMATS)}")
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


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard
def main(cfg: DictConfig) -> None:
    require(cfg.get("rollout", None) is not None, "rollout options missing; add +rollout=default")
    summary = rollout(cfg, hydra_output_dir())
    print(json.dumps(summary), flush=True)


def with_rollout_defaults(argv: list[str]) -> list[str]:
    """Compose conf/rollout/default.yaml unless the command line picks a rollout config itself."""
    if any(a.split("=", 1)[0].lstrip("+~") == "rollout" for a in argv[1:] if "=" in a):
        return argv
    return argv + ["+rollout=default"]


if __name__ == "__main__":
    sys.argv = with_rollout_defaults(sys.argv)
    run_main(main)
