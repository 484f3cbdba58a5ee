"""A rollout's files: the video (MP4 through FFMPEG's H.264, or GIF) and the matched key-frame figure."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bookrl.analysis.labels import controller_label
from bookrl.task.phase import PHASE_NAMES
from bookrl.video.overlay import outcome_text

VIDEO_FORMATS = ("mp4", "gif")  # rollout.format: the files write_video writes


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
