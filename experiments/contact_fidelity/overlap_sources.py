"""Where each episode's deepest lateral overlap happens (the diagnosis behind experiments/contact_fidelity/notes.md).

    python experiments/contact_fidelity/overlap_sources.py --bank clearance_1mm --n 32 [--experiment residual --checkpoint CKPT] \
        [Hydra overrides...]

Runs the first n conditions in-process and, for every episode, records the contact that set its
deepest lateral overlap: the body (neighbour or side wall), where on the neighbour it lies (distance
behind the neighbour's front face: the rounded spine edge is the first spine_radius_m), whether the hand
still touched the book at that substep (held or released), the contact's normal force and the book's
speed along the normal. Prints one line per episode above --min-mm and a summary by source.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p

from bookrl.config import compose_config
from bookrl.evaluation import evaluate
from bookrl.sim import contacts

RECORDS: list[dict] = []
_sample = contacts.BookContactProbe.sample
_reset = contacts.BookContactProbe.reset


def _traced_sample(self):
    before = self.lateral_m
    _sample(self)
    self.substeps = getattr(self, "substeps", 0) + 1
    if self.lateral_m <= before:
        return
    c = self.c
    pts = [pt for pt in c.getContactPoints(bodyA=self.book) if pt[2] != self.robot and abs(pt[7][1]) > 0.7]
    pt = max(pts, key=lambda q: -q[8])
    npos, nq = c.getBasePositionAndOrientation(pt[2])
    R = np.array(p.getMatrixFromQuaternion(nq)).reshape(3, 3)
    local = R.T @ (np.array(pt[6]) - npos)
    held = bool(c.getContactPoints(bodyA=self.book, bodyB=self.robot))
    v, _ = c.getBaseVelocity(self.book)
    self.best = {
        "depth_mm": -pt[8] * 1000,
        "body": pt[2],
        "local_x_mm": float(local[0]) * 1000,
        "held": held,
        "force_n": pt[9],
        "v_n_mms": float(np.dot(v, pt[7])) * 1000,
        "substep": self.substeps,
        "points": len(pts),
    }


def _traced_reset(self):
    if getattr(self, "best", None) is not None:
        RECORDS.append(self.best)
    self.best, self.substeps = None, 0
    _reset(self)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bank", default="clearance_1mm")
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--experiment", default="nominal")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--min-mm", type=float, default=0.2)
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()
    contacts.BookContactProbe.sample = _traced_sample
    contacts.BookContactProbe.reset = _traced_reset
    overrides = [
        f"+experiment={args.experiment}",
        f"eval.bank={args.bank}",
        f"eval.n={args.n}",
        "eval.progress=false",
        f"env.num_envs={min(args.n, 32)}",
        "env.num_workers=0",
        *args.overrides,
    ]
    if args.checkpoint:
        overrides.append(f"checkpoint={args.checkpoint}")
    cfg = compose_config(overrides)
    depth_m = float(cfg.env.shelf.slot_depth_m)
    with tempfile.TemporaryDirectory() as tmp:
        s = evaluate(cfg, Path(tmp))
        with open(Path(tmp) / "results.csv") as f:
            per_condition = [float(r["lateral_overlap_mm"]) for r in csv.DictReader(f)]
    print(f"success {s['success_rate']:.1%}, overlap {s['overlap_mm']}")
    # the runner may replay finished scenes until the batch is done: match each condition's overlap to a record
    found = [min(RECORDS, key=lambda r: abs(r["depth_mm"] - mm), default=None) for mm in per_condition]
    found = [r if r is not None and abs(r["depth_mm"] - mm) < 1e-3 else None for r, mm in zip(found, per_condition)]
    deep = [r for r, mm in zip(found, per_condition) if r is not None and mm > args.min_mm]
    print(f"{len(deep)} of {len(per_condition)} conditions deeper than {args.min_mm} mm")
    print("depth(mm) behind-front(mm) held force(N) v_n(mm/s) substep points")
    for r in sorted(deep, key=lambda r: -r["depth_mm"]):
        behind = r["local_x_mm"] + depth_m / 2 * 1000
        print(
            f"{r['depth_mm']:8.3f} {behind:15.1f} {str(r['held']):5s} {r['force_n']:8.1f} {r['v_n_mms']:9.1f} "
            f"{r['substep']:7d} {r['points']:6d}"
        )


if __name__ == "__main__":
    main()
