"""The text on a rollout's frames (controller, time, phase, insertion depth; the outcome on the last), and two
clips side by side."""

from __future__ import annotations

import numpy as np

from bookrl.task.phase import PHASE_NAMES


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
