"""Training logs as arrays: the scalars TorchRL's CSVLogger wrote, per run or merged over one run's folders.

Steps are whatever the trainer passed as ``step`` (frames in bookrl); bookrl.analysis.figures draws them
(training_dynamics), bookrl.training and python -m bookrl.bench read them.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np


def _read_scalar_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    steps, vals = [], []
    with open(path, newline="") as fh:
        for row in csv.reader(fh):
            if len(row) < 2:
                continue
            try:
                s, v = float(row[0]), float(row[1])
            except ValueError:  # a header line or a partially written last row
                continue
            steps.append(s)
            vals.append(v)
    if not steps:
        return np.zeros(0), np.zeros(0)
    steps_a, vals_a = np.asarray(steps), np.asarray(vals)
    # CSVLogger appends; a resumed run can rewrite a step: keep its last value.
    order = np.argsort(steps_a, kind="stable")
    steps_a, vals_a = steps_a[order], vals_a[order]
    keep = np.append(steps_a[1:] != steps_a[:-1], True)
    steps_a, vals_a = steps_a[keep], vals_a[keep]
    if np.all(steps_a == np.round(steps_a)):
        steps_a = steps_a.astype(np.int64)
    return steps_a, vals_a


def _scalars_dirs(root: Path) -> list[Path]:
    """Top-most directories named ``scalars`` under root (root itself included)."""
    if root.name == "scalars":
        return [root]
    found = []
    for dirpath, dirnames, _ in os.walk(root):
        if "scalars" in dirnames:
            found.append(Path(dirpath) / "scalars")
        # never descend into a scalars dir (its subfolders are parts of names)
        dirnames[:] = sorted(d for d in dirnames if d != "scalars")
    return sorted(found)


def load_csv_scalar_runs(log_dir) -> dict[Path, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """All TorchRL CSVLogger experiments under ``log_dir``, keyed by experiment dir."""
    root = Path(log_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"log directory not found: {root}")
    runs = {}
    for sdir in _scalars_dirs(root):
        scalars = {}
        for f in sorted(sdir.rglob("*.csv")):
            name = f.relative_to(sdir).with_suffix("").as_posix()
            scalars[name] = _read_scalar_csv(f)
        if scalars:
            runs[sdir.parent] = scalars
    return runs


def load_csv_scalars(log_dir) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read TorchRL ``CSVLogger`` scalars into ``{name: (steps, values)}``.

    TorchRL 0.14 writes ``<log_dir>/<exp_name>/scalars/<name>.csv`` with
    headerless rows ``step,value``; a ``/`` in a scalar name becomes
    subfolders (``rollout/success_trailing`` ->
    ``scalars/rollout/success_trailing.csv``). ``log_dir`` is searched
    recursively, so a Hydra run dir, the logger dir or the experiment dir all
    work. Steps are whatever the trainer passed as ``step`` (frames in bookrl).

    If several experiments are found and they log the same scalar name, this
    raises ``ValueError`` (use :func:`load_csv_scalar_runs` for multi-seed
    directories) instead of silently mixing runs.
    """
    runs = load_csv_scalar_runs(log_dir)
    if not runs:
        raise FileNotFoundError(f"no CSVLogger scalars (a 'scalars' folder with .csv files) under {log_dir}")
    merged: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    origin: dict[str, Path] = {}
    for run_dir, scalars in runs.items():
        for name, val in scalars.items():
            if name in merged:
                raise ValueError(
                    f"scalar {name!r} is logged by several runs under {log_dir} "
                    f"({origin[name]} and {run_dir}); pass one run dir or use load_csv_scalar_runs"
                )
            merged[name], origin[name] = val, run_dir
    return merged
