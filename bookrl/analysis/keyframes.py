"""Matched key frames of two rollouts as one figure, one row per controller (written as PNG and PDF)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from bookrl.analysis.figures import save_figure
from bookrl.analysis.labels import controller_label


def _as_image(frame, where: str) -> np.ndarray:
    img = np.asarray(frame)
    if img.ndim == 2:
        return img
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ValueError(f"{where}: expected an HxWx3 (or x4) RGB image, got shape {img.shape}")
    return img


def qualitative_sequence(
    frames_a: Sequence[np.ndarray],
    frames_b: Sequence[np.ndarray],
    labels_a: Sequence[str],
    labels_b: Sequence[str],
    out_dir,
    stem: str = "matched_sequence",
    row_titles: tuple[str, str] = (controller_label("nominal"), controller_label("residual")),
) -> tuple[Path, Path]:
    """Two rows of key frames (RGB uint8 arrays) from matched rollouts, one row per controller."""
    rows = [(list(frames_a), list(labels_a)), (list(frames_b), list(labels_b))]
    for r, (frames, labels) in enumerate(rows):
        if len(frames) != len(labels):
            raise ValueError(f"row {r}: {len(frames)} frames but {len(labels)} labels")
    ncols = max(len(frames_a), len(frames_b))
    if ncols == 0:
        raise ValueError("qualitative_sequence: no frames")
    aspect = 1.0
    for frames, _ in rows:
        if frames:
            h, w = np.asarray(frames[0]).shape[:2]
            aspect = h / max(w, 1)
            break
    cell_w = 2.0
    fig = Figure(figsize=(cell_w * ncols + 0.6, 2 * (cell_w * aspect + 0.35)))
    axes = np.atleast_2d(fig.subplots(2, ncols, squeeze=False))
    for r, (frames, labels) in enumerate(rows):
        for c in range(ncols):
            ax = axes[r, c]
            ax.set_xticks([])
            ax.set_yticks([])
            if c < len(frames):
                ax.imshow(_as_image(frames[c], f"row {r}, frame {c}"))
                ax.set_title(str(labels[c]), fontsize=8)
            else:
                ax.axis("off")
        axes[r, 0].set_ylabel(row_titles[r], fontsize=10)
        if not frames:
            axes[r, 0].axis("on")
            axes[r, 0].set_xticks([])
            axes[r, 0].set_yticks([])
    fig.tight_layout()
    return save_figure(fig, out_dir, stem)
