"""Can the gripper hold each book of a bank at rest? The arm is servoed at its start pose with the fingers
squeezing, for --seconds; the book's largest displacement is its slip. A book that slips out at rest fails
whatever the controller does (its episode ends `grasp_lost`).

    python experiments/grasp/grasp_hold.py --bank deploy_xarm7_3mm --n 200 [--results RESULTS_CSV] [Hydra overrides...]
    python experiments/grasp/grasp_hold.py --bank books_3mm --n 200 +experiment=residual

Default overrides: +experiment=deployment (xArm7, movable neighbours, varied books). Writes --out (CSV, one row
per condition: book mass, friction, the horizontal lever from the fingers to the book's centre, the gravity
torque about the grasp over the friction coefficient, the slip) and prints a summary: how many slip, and how
well a threshold on torque / friction separates held from slipped books. --results (a results.csv of the same
bank) adds each condition's failure mode.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from bookrl import banks
from bookrl.analysis.grasp import HELD_MAX_SLIP_MM, hold_slip
from bookrl.cli import cli_guard
from bookrl.config import compose_config
from bookrl.scenario import GRAVITY_M_S2, hold_torque_per_mu, take


def hold(cfg, bank: str, n: int, seconds: float):
    """(rows, per-condition slip in m, lever in m) of the first n conditions of the bank."""
    from bookrl.robot import robot_from_cfg

    rows, _ = banks.load(bank, cfg.env, robot_from_cfg(cfg.robot).dof)
    rows = take(rows, slice(0, n))
    slip, lever = hold_slip(cfg, rows, seconds)
    return rows, slip, lever


def best_threshold(score: np.ndarray, held: np.ndarray) -> tuple[float, float]:
    """(threshold, accuracy) of the rule `held iff score <= threshold` that classifies most conditions right."""
    cands = np.unique(score)
    acc = np.array([np.mean((score <= s) == held) for s in cands])
    k = int(np.argmax(acc))
    return float(cands[k]), float(acc[k])


def summary(a, robot: str, score, held, slip, mass, modes: dict) -> list[str]:
    slipped = ~held
    mm = slip * 1000
    thr, acc = best_threshold(score, held)
    out = [
        f"{a.bank}, first {a.n}, {robot}, {a.seconds:g} s at rest: {int(slipped.sum())} slip >= {HELD_MAX_SLIP_MM:g} mm "
        f"({int((mm > 30).sum())} > 30 mm); slip median / p90 {np.median(mm):.2f} / {np.percentile(mm, 90):.2f} mm",
        f"held iff m g lever / mu <= {thr:.3f} N m classifies {acc:.1%}; "
        + (f"largest held {score[held].max():.3f} N m" if held.any() else "no book held"),
    ]
    if slipped.any():
        out.append(
            f"smallest slipped {score[slipped].min():.3f} N m; "
            f"slipped books {mass[slipped].min():.2f}-{mass[slipped].max():.2f} kg"
        )
    if modes:
        failed = np.array([modes.get(i, "") != "success" for i in range(a.n)])
        out.append(
            f"of the {int(slipped.sum())} slipped, {int((failed & slipped).sum())} fail in the results; "
            f"of the {int(held.sum())} held, {int((~failed & held).sum())} succeed ({np.mean(~failed[held]):.1%})"
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bank", default="deploy_xarm7_3mm")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--results", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("outputs/grasp_hold.csv"))
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args(argv)
    overrides = (
        a.overrides if any(o.startswith("+experiment=") for o in a.overrides) else ["+experiment=deployment", *a.overrides]
    )
    cfg = compose_config(["env.num_workers=0", "controller=nominal", *overrides])
    rows, slip, lever = hold(cfg, a.bank, a.n, a.seconds)
    mass, mu = rows["book_mass"], rows["book_friction"]
    # N m of gravity torque per unit friction coefficient: the quantity env.book.max_hold_torque_per_mu_nm limits
    rear = float(cfg.env.grasp.rear_face_behind_tcp_m)
    score = hold_torque_per_mu(mass, rows["book_size"][:, 0], mu, rows["g_depth"], rows["g_vertical"], rear)
    # the lever as the scene has it (the book centre's distance from the finger axis) agrees with the formula's
    assert np.allclose(score, mass * GRAVITY_M_S2 * lever / mu, rtol=1e-6), "hold_torque_per_mu and the scene disagree"
    held = slip * 1000 < HELD_MAX_SLIP_MM
    modes = {}
    if a.results is not None:
        with open(a.results) as fh:
            modes = {int(r["id"]): r["failure_mode"] for r in csv.DictReader(fh)}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    with open(a.out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["id", "mass_kg", "friction", "lever_m", "torque_per_mu_nm", "slip_mm", "held", "failure_mode"])
        for i in range(a.n):
            w.writerow(
                [
                    i,
                    f"{mass[i]:.3f}",
                    f"{mu[i]:.3f}",
                    f"{lever[i]:.4f}",
                    f"{score[i]:.3f}",
                    f"{slip[i] * 1000:.2f}",
                    bool(held[i]),
                    modes.get(i, ""),
                ]
            )
    for line in summary(a, cfg.robot.name, score, held, slip, mass, modes):
        print(line)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(cli_guard(main)())  # a BookRLError (an unknown bank...): one line on stderr, exit code 2
