"""Result figures for bookrl (each written as PNG and PDF): the protocols' bars and curves, the training
dynamics. Training logs are read by bookrl.analysis.scalar_logs, rollouts' key frames drawn by
bookrl.analysis.keyframes.

Conventions:
- success rates passed in are fractions in [0, 1] (as in ``summary.json`` and
  the training logs); figures show percent.
- paper reference values (``paper=`` arguments) are in percent
  (``bookrl.analysis.paper.point_percents``).

Figures are built on ``matplotlib.figure.Figure`` directly (no pyplot), so no
GUI backend is touched and no global figure state leaks; PNGs are rendered by
Agg and PDFs by matplotlib's PDF backend.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from bookrl.analysis.labels import controller_label
from bookrl.analysis.scalar_logs import load_csv_scalars  # main's input (bookrl.training reads it from here too)

__all__ = [
    "save_figure",
    "controller_bars",
    "robustness_curves",
    "training_dynamics",
]

# Colours of the controller variants (display names: bookrl.analysis.labels).
_COLORS = {"nominal": "#7f7f7f", "ppo_only": "#d62728", "residual": "#1f77b4"}
PNG_DPI = 200
# Bar labels (percentage points): a label this close to the paper marker moves above it, by the gap.
BAR_LABEL_CLEAR_PCT = 6.0
BAR_LABEL_GAP_PCT = 2.0
BAR_YMAX_PCT = 112  # room above 100 % for the labels
_FALLBACK_COLORS = ["#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22"]

Scalars = Mapping[str, tuple[np.ndarray, np.ndarray]]
TRAILING_EPISODES = "rollout/episodes_trailing"  # episodes in the trailing window at each logged step
RESTARTED_WINDOW_FRAC = 0.5  # see _full_window
PERCENT_BOUNDS = (0.0, 100.0)


def _color(name: str, i: int) -> str:
    return _COLORS.get(name, _FALLBACK_COLORS[i % len(_FALLBACK_COLORS)])


def _check_fractions(values, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    finite = arr[np.isfinite(arr)]
    if finite.size and (finite.min() < 0.0 or finite.max() > 1.0):
        raise ValueError(f"{what}: success rates must be fractions in [0, 1], got {finite.tolist()}")
    return arr


def _mean_sd(values) -> tuple[float, float]:
    arr = np.asarray(list(values), dtype=float)
    if arr.size == 0:
        return float("nan"), float("nan")
    # one value (one seed, or the deterministic nominal): no spread to draw
    return float(arr.mean()), float(arr.std(ddof=1)) if arr.size > 1 else float("nan")


def save_figure(fig: Figure, out_dir, stem: str) -> tuple[Path, Path]:
    """Write ``fig`` to ``out_dir/stem.png`` and ``out_dir/stem.pdf``; return both paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    png, pdf = out / f"{stem}.png", out / f"{stem}.pdf"
    fig.savefig(png, dpi=PNG_DPI, bbox_inches="tight")
    fig.savefig(pdf, bbox_inches="tight")
    return png, pdf


def controller_bars(
    results: Mapping[str, Sequence[float]],
    out_dir,
    stem: str = "controller_comparison",
    title: str = "Controller comparison (3 mm clearance)",
    paper: Mapping[str, float] | None = None,
) -> tuple[Path, Path]:
    """Bar chart of success rate (%) per controller: mean +- sample SD over seeds.

    ``results[name]`` is the list of per-seed success fractions (one entry for a
    deterministic controller). ``paper[name]`` (percent) adds a reference marker.
    """
    if not results:
        raise ValueError("controller_bars: results is empty")
    names = list(results)
    stats = []
    for name in names:
        vals = _check_fractions(results[name], f"controller_bars[{name}]")
        stats.append(_mean_sd(vals * 100.0) + (len(vals),))

    fig = Figure(figsize=(max(3.5, 1.3 * len(names) + 1.5), 3.6))
    ax = fig.add_subplot()
    x = np.arange(len(names))
    means = np.array([s[0] for s in stats])
    sds = np.array([s[1] for s in stats])
    colors = [_color(n, i) for i, n in enumerate(names)]
    ax.bar(
        x, np.nan_to_num(means), yerr=sds, capsize=4, color=colors, edgecolor="black", linewidth=0.6, error_kw={"elinewidth": 1.0}
    )
    for xi, name, (m, s, k) in zip(x, names, stats):
        if math.isnan(m):
            continue
        txt = f"{m:.1f}" if k < 2 else f"{m:.1f}±{s:.1f}"
        top = m + (s if k > 1 else 0.0)  # one value: no spread, label on the bar
        ref = (paper or {}).get(name)
        if ref is not None and abs(ref - top) < BAR_LABEL_CLEAR_PCT:  # keep clear of the paper marker
            top = max(top, ref + BAR_LABEL_GAP_PCT)
        ax.text(xi, min(top, 100.0) + BAR_LABEL_GAP_PCT, txt, ha="center", va="bottom", fontsize=8)
    if paper:
        px = [xi for xi, n in zip(x, names) if paper.get(n) is not None]
        py = [paper[n] for n in names if paper.get(n) is not None]
        if px:
            ax.scatter(px, py, marker="D", s=28, color="black", facecolor="white", zorder=5, label="paper")
            ax.legend(loc="upper left", fontsize=8, frameon=False)
    ax.set_xticks(x)
    ax.set_xticklabels([controller_label(n) for n in names])
    ax.set_ylabel("Success rate (%)")
    ax.set_ylim(0, BAR_YMAX_PCT)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.set_axisbelow(True)
    return save_figure(fig, out_dir, stem)


def _paper_points(ref, x: Sequence[float]) -> tuple[list[float], list[float]]:
    """Paper reference as (xs, ys): a list aligned with x (None = absent) or a {x: value} dict."""
    if isinstance(ref, Mapping):
        pts = [(float(k), float(v)) for k, v in ref.items() if v is not None]
    else:
        ref = list(ref)
        if len(ref) != len(x):
            raise ValueError(f"paper reference has {len(ref)} values for {len(x)} sweep points")
        pts = [(float(xi), float(v)) for xi, v in zip(x, ref) if v is not None]
    pts.sort()
    return [p[0] for p in pts], [p[1] for p in pts]


def _percent_mean_sd(per_x, what: str):
    """Per x: mean and sample SD (%) of the per-seed fractions; whether any point has several seeds."""
    ms, ss, multi = [], [], False
    for vals in per_x:
        arr = _check_fractions(list(vals), what) * 100.0
        m, s = _mean_sd(arr)
        ms.append(m)
        ss.append(s)
        multi |= arr.size > 1
    return np.array(ms), np.array(ss), multi


def robustness_curves(
    x: Sequence[float],
    series: Mapping[str, Sequence[Sequence[float]]],
    xlabel: str,
    out_dir,
    stem: str,
    paper: Mapping[str, object] | None = None,
    title: str | None = None,
) -> tuple[Path, Path]:
    """Success (%) vs sweep value, one line per controller, mean +- sample SD over seeds.

    ``series[name][i]`` is the list of per-seed success fractions at ``x[i]``
    (empty list = not evaluated there). SD is drawn as a shaded band and error
    bars where a point has two or more seeds. ``paper[name]`` (percent) is either
    a list aligned with ``x`` (``None`` where the paper gives no value) or a
    ``{x_value: percent}`` dict; drawn as open markers.
    """
    xs = np.asarray(list(x), dtype=float)
    if xs.size == 0:
        raise ValueError("robustness_curves: x is empty")
    if not series:
        raise ValueError("robustness_curves: series is empty")
    fig = Figure(figsize=(4.4, 3.4))
    ax = fig.add_subplot()
    for i, (name, per_x) in enumerate(series.items()):
        per_x = list(per_x)
        if len(per_x) != xs.size:
            raise ValueError(f"robustness_curves[{name}]: {len(per_x)} points for {xs.size} x values")
        ms, ss, multi = _percent_mean_sd(per_x, f"robustness_curves[{name}]")
        c = _color(name, i)
        ax.errorbar(
            xs,
            ms,
            yerr=ss if multi else None,
            marker="o",
            ms=4,
            capsize=3,
            color=c,
            label=controller_label(name) + (" (mean ± SD)" if multi else ""),
        )
        if multi:
            ax.fill_between(xs, ms - ss, ms + ss, color=c, alpha=0.18, linewidth=0)
        if paper and paper.get(name) is not None:
            px, py = _paper_points(paper[name], list(xs))
            ax.plot(px, py, linestyle="none", marker="D", ms=5, mfc="white", mec=c, label=f"{controller_label(name)} (paper)")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("Success rate (%)")
    ax.set_ylim(-2, 102)
    ax.set_xticks(xs)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, frameon=False, loc="best")
    if title:
        ax.set_title(title, fontsize=10)
    return save_figure(fig, out_dir, stem)


def _aggregate_runs(curves: list[tuple[np.ndarray, np.ndarray]]):
    """Mean and sample SD of several (x, y) curves on the first run's x grid within the common range."""
    curves = [(np.asarray(x, float), np.asarray(y, float)) for x, y in curves if len(x)]
    if not curves:
        return None
    if len(curves) == 1:
        x, y = curves[0]
        return x, y, None
    lo = max(c[0][0] for c in curves)
    hi = min(c[0][-1] for c in curves)
    grid = curves[0][0]
    grid = grid[(grid >= lo) & (grid <= hi)]
    if grid.size == 0:
        x, y = curves[0]
        return x, y, None
    ys = np.stack([np.interp(grid, x, y) for x, y in curves])
    return grid, ys.mean(axis=0), ys.std(axis=0, ddof=1)


def _frames_formatter(v, _pos):
    if abs(v) >= 1e6:
        return f"{v / 1e6:g}M"
    if abs(v) >= 1e3:
        return f"{v / 1e3:g}k"
    return f"{v:g}"


def _no_data(ax, title: str) -> None:
    ax.set_title(title, fontsize=9)
    ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes, fontsize=10, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])


def _loc_index(key: str) -> tuple[int, str]:
    tail = key.rsplit("/", 1)[-1]
    return (int(tail), tail) if re.fullmatch(r"\d+", tail) else (10**9, tail)


def _full_window(run: Scalars, key: str) -> tuple[np.ndarray, np.ndarray]:
    """A trailing-window scalar (rollout/*) without the points of a window restarted by a resume: runs resumed
    from checkpoints written before the window was saved in them (bookrl.checkpoint.training_payload) start an
    empty window, and its first points average a handful of episodes. A point whose window holds fewer than
    RESTARTED_WINDOW_FRAC of the most episodes any earlier point's held is such a one."""
    x, y = run[key]
    counts = run.get(TRAILING_EPISODES)
    if not key.startswith("rollout/") or counts is None or len(x) == 0 or len(counts[0]) == 0:
        return x, y
    n = np.interp(np.asarray(x, float), np.asarray(counts[0], float), np.asarray(counts[1], float))
    before = np.maximum.accumulate(np.concatenate([[0.0], n[:-1]]))
    keep = n >= RESTARTED_WINDOW_FRAC * before
    return x[keep], y[keep]


def _draw_curve(ax, runs: list, key: str, label=None, color=None, scale: float = 1.0, bounds=None) -> bool:
    """Mean (and sample-SD band over several runs, clipped to bounds where the quantity has them, e.g. a
    fraction) of one scalar; False when no run logs it."""
    res = _aggregate_runs([_full_window(r, key) for r in runs if key in r])
    if res is None:
        return False
    x, m, s = res
    (line,) = ax.plot(x, m * scale, label=label, color=color, lw=1.4)
    if s is not None:
        lo, hi = (m - s) * scale, (m + s) * scale
        if bounds is not None:
            lo, hi = np.clip(lo, *bounds), np.clip(hi, *bounds)
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.18, linewidth=0)
    return True


def _finish_panel(ax, drawn: bool, title: str, ylabel: str, legend: dict | None = None) -> None:
    if not drawn:
        _no_data(ax, title)
        return
    ax.set_title(title, fontsize=9)
    ax.set_ylabel(ylabel)
    if legend is not None:
        ax.legend(**legend)


def _panels(axes, runs: list, keys: list[str]) -> None:
    """The four panels (a)-(d) of training_dynamics."""
    (ax_a, ax_b), (ax_c, ax_d) = axes
    _finish_panel(
        ax_a,
        _draw_curve(ax_a, runs, "rollout/success_trailing", color=_COLORS["residual"], scale=100.0, bounds=PERCENT_BOUNDS),
        "(a) Rollout success (trailing window)",
        "Success (%)",
    )
    fail_keys = [k for k in keys if k.startswith("rollout/failure_frac/")]
    drawn = [
        _draw_curve(ax_b, runs, k, label=k[len("rollout/failure_frac/") :], scale=100.0, bounds=PERCENT_BOUNDS) for k in fail_keys
    ]
    _finish_panel(
        ax_b,
        any(drawn),
        "(b) Failure composition (among failures)",
        "Share of failed episodes (%)",
        {"fontsize": 7, "frameon": False, "ncol": 2},
    )
    loc_keys = sorted((k for k in keys if k.startswith("rollout/success_loc/")), key=_loc_index)
    drawn = [
        _draw_curve(ax_c, runs, k, label=k.rsplit("/", 1)[-1], color=f"C{i % 10}", scale=100.0, bounds=PERCENT_BOUNDS)
        for i, k in enumerate(loc_keys)
    ]
    _finish_panel(
        ax_c,
        any(drawn),
        "(c) Success per shelf location",
        "Success (%)",
        {"title": "location", "fontsize": 6, "title_fontsize": 7, "frameon": False, "ncol": 5},
    )
    _finish_panel(
        ax_d, _draw_curve(ax_d, runs, "rollout/success_length", color="#2ca02c"), "(d) Mean successful-episode length", "Steps"
    )


def training_dynamics(
    scalars: Scalars | Sequence[Scalars],
    out_dir,
    stem: str = "training_dynamics",
) -> tuple[Path, Path]:
    """The paper's four training-dynamics panels from training logs.

    ``scalars`` maps names to ``(frames, values)`` (e.g. from
    :func:`load_csv_scalars`); a list of such dicts (one per seed) draws the
    mean with a sample-SD band. Keys used:
    (a) ``rollout/success_trailing`` (fraction); (b) ``rollout/failure_frac/<mode>``
    (fraction of failed episodes, one line per mode); (c)
    ``rollout/success_loc/<i>`` (fraction, one line per shelf location);
    (d) ``rollout/success_length`` (steps). A panel whose keys are absent says
    "no data".
    """
    runs = [scalars] if isinstance(scalars, Mapping) else list(scalars)
    keys = sorted({k for r in runs for k in r})
    fig = Figure(figsize=(9.0, 6.4))
    axes = fig.subplots(2, 2)
    _panels(axes, runs, keys)
    for ax in axes.flat:
        if ax.has_data():
            ax.set_xlabel("Frames (transitions)")
            ax.xaxis.set_major_formatter(FuncFormatter(_frames_formatter))
            ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out_dir, stem)


def main(argv: Sequence[str] | None = None) -> int:
    """python -m bookrl.analysis.figures RUN_DIR [RUN_DIR ...] [--out DIR]: training dynamics of one
    training run, or mean +- sample SD over several (e.g. one per seed), from their CSV logs."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m bookrl.analysis.figures", description=main.__doc__)
    ap.add_argument("runs", nargs="+", help="training run dirs (with logs/ from logger=csv)")
    ap.add_argument("--out", default=None, help="output dir (default: the first run dir)")
    args = ap.parse_args(argv)
    try:
        scalars = [load_csv_scalars(Path(r) / "logs") for r in args.runs]
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    png, pdf = training_dynamics(scalars[0] if len(scalars) == 1 else scalars, args.out or args.runs[0])
    print(png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
