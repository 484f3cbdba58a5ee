"""Does the gripper hold a book at rest? The measurement behind env.book.max_hold_torque_per_mu_nm.

The arm is servoed at each condition's start pose with the fingers squeezing for `seconds`; the book's largest
displacement is its slip. A book that slips out at rest fails whatever the controller does (grasp_lost).
experiments/grasp/grasp_hold.py runs it over a bank; experiments/grasp/results/grasp_hold.md has the numbers.
"""

from __future__ import annotations

import numpy as np

HELD_MAX_SLIP_MM = 5.0  # a book that moves less than this at rest is held


def hold_slip(cfg, rows: dict, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """(slip in m, lever in m) per row: the book's largest displacement while held still, and its centre's
    distance from the finger (closing) axis, TCP y: the lever of its weight."""
    from bookrl.control.drive import servo_torque_caps
    from bookrl.control.release import GRIP_HOLD
    from bookrl.factory import make_task

    n = len(rows["index"])
    task = make_task(cfg, num_envs=n)
    try:
        task.reset(rows=rows)
        L = task.L
        start = task.state.copy()
        lever = np.linalg.norm(task.slip.offset[:, [0, 2]], axis=1)
        slip = np.zeros(n)
        caps = servo_torque_caps(task.J, task.cfg.control.drive)  # the servo's, as in an episode, at the start pose
        for _ in range(int(round(seconds * task.control_hz))):
            state = task.pool.step(start[:, L.q], np.full(n, GRIP_HOLD), task.n_sub, caps)
            slip = np.maximum(slip, np.linalg.norm(state[:, L.book_pos] - start[:, L.book_pos], axis=1))
    finally:
        task.close()
    return slip, lever
