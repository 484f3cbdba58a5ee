"""Trace one episode's book contacts substep by substep (the tool behind experiments/contact_fidelity/notes.md).

    python experiments/contact_fidelity/contact_trace.py --bank clearance_1mm --row 2 [--window 12] [Hydra overrides...]

Runs the nominal controller on one bank row in-process and records, after every physics substep:
the deepest lateral overlap and its contact-point count and normal force, the book's velocity along
that contact normal, the book's and the hand's angular velocity, and the geometric depth of the
book's deepest corner inside the touching neighbour's main box (a check on the manifold's number;
only with env.contact.static_maximal=false, nan otherwise).
Prints the substeps around the deepest overlap and the share of substeps above 0.25 mm.
"""

from __future__ import annotations

import argparse

import numpy as np
import pybullet as p

from bookrl import banks
from bookrl.config import compose_config
from bookrl.factory import make_task
from bookrl.scenario import take


def corner_depth_mm(c, book, size, body) -> float:
    """Deepest book corner inside the first (main) box child of `body`, along its y faces (mm)."""
    bp, bq = c.getBasePositionAndOrientation(book)
    R = np.array(p.getMatrixFromQuaternion(bq)).reshape(3, 3)
    corners = np.array([bp + R @ (size / 2 * np.array(s)) for s in np.ndindex(2, 2, 2) for s in [np.array(s) * 2 - 1]])
    npos, nq = c.getBasePositionAndOrientation(body)
    NR = np.array(p.getMatrixFromQuaternion(nq)).reshape(3, 3)
    shape = c.getCollisionShapeData(body, -1)[0]
    half, offset = np.array(shape[3]) / 2, np.array(shape[5])
    local = (corners - npos) @ NR - offset
    inside = np.all(np.abs(local) <= half + 1e-9, axis=1)
    return float(np.max(half[1] - np.abs(local[inside, 1]))) * 1000 if inside.any() else 0.0


def substep_record(scene) -> tuple:
    """After one substep: deepest lateral book contact (mm), the corner check (mm), contact points,
    total normal force (N), book normal velocity (mm/s), book and hand angular velocity (deg/s)."""
    c, hand = scene.c, scene.robot_body
    pts = [pt for pt in c.getContactPoints(bodyA=scene.book) if pt[2] != hand.body and abs(pt[7][1]) > 0.7]
    v, w = c.getBaseVelocity(scene.book)
    hand_w = c.getLinkState(hand.body, hand.tcp_idx, computeLinkVelocity=1)[7]
    if pts:
        deepest = max(pts, key=lambda pt: -pt[8])
        depth, normal = -deepest[8] * 1000, np.array(deepest[7])
        multibody = not scene.cfg["contact"]["static_maximal"]  # the corner check needs shape data
        geo = corner_depth_mm(c, scene.book, scene.book_size, deepest[2]) if multibody else float("nan")
    else:
        depth, normal, geo = 0.0, np.zeros(3), 0.0
    return (depth, geo, len(pts), sum(pt[9] for pt in pts), float(np.dot(v, normal)) * 1000, *np.degrees(w), *np.degrees(hand_w))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bank", default="clearance_1mm")
    ap.add_argument("--row", type=int, default=2)
    ap.add_argument("--window", type=int, default=12)
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()
    # The configuration as given: PyBullet answers getCollisionShapeData (the corner check) only for
    # multibodies, so the corner column needs env.contact.static_maximal=false, which leaves the box
    # model's trajectories identical (tested) but not the sat_hull model's (env=fidelity: row 73 of
    # clearance_1mm reads 0.195 mm deepest with multibody neighbours, 0.558 mm as configured).
    cfg = compose_config(["env.num_envs=1", "env.num_workers=0", *args.overrides])
    task = make_task(cfg, mode="nominal")
    rows, _ = banks.load(args.bank, cfg.env, task.robot.dof)
    task.reset(None, take(rows, [args.row]))
    scene = task.pool.local.scenes[0]
    c = scene.c
    log = []
    step = c.stepSimulation

    def traced_step():
        step()
        log.append((len(log), *substep_record(scene)))

    c.stepSimulation = traced_step
    for _ in range(task.max_steps):
        _, _, _, term, trunc, info = task.step(np.zeros((1, 6)))
        if term[0] or trunc[0]:
            break
    S = np.array(log)
    k = int(np.argmax(S[:, 1]))
    print(
        f"row {args.row} of {args.bank}: failure mode {int(info['failure_mode'][0])}, {len(S)} substeps, deepest "
        f"{S[k, 1]:.3f} mm at substep {k}; substeps above 0.25 mm: {np.mean(S[:, 1] > 0.25):.0%}"
    )
    print("substep  depth(mm) corner(mm) points force(N)  book v_n(mm/s)  book w x/y/z (deg/s)     hand w x/y/z (deg/s)")
    for r in S[max(0, k - args.window) : k + args.window // 2]:
        print(
            f"{int(r[0]):7d} {r[1]:9.3f} {r[2]:10.3f} {int(r[3]):6d} {r[4]:8.1f} {r[5]:14.1f}  "
            f"{r[6]:6.1f} {r[7]:6.1f} {r[8]:6.1f}    {r[9]:6.1f} {r[10]:6.1f} {r[11]:6.1f}"
        )
    task.close()


if __name__ == "__main__":
    main()
