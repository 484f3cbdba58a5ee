"""Facts about the in-hand slip (bookrl.task.slip) and its reward term (bookrl.task.reward):
the slip is the book centre's displacement in the TCP frame, the grasp is lost past env.fault.drop_slip_m, and
env.reward.slip_per_mm penalises each mm the slip grows (0 by default: the paper's reward, unchanged)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bookrl.task.reward import TERMS, reward_terms
from bookrl.task.slip import in_hand_slip
from bookrl.task.slot_frame import task_state
from bookrl.task.terminations import FaultThresholds, terminations

from .conftest import make_cfg

BOOK = np.array([[0.2, 0.03, 0.24]])


def _state(book_pos, tcp_pos, tcp_rot):
    """One scene's task state, the slot at the world origin and the book upright (identity rotation)."""
    quat = np.array([[0.0, 0.0, 0.0, 1.0]])
    return task_state(np.asarray([book_pos], float), quat, np.asarray([tcp_pos], float), tcp_rot[None], np.zeros((1, 3)), BOOK)


def test_slip_is_the_book_displacement_in_the_tcp_frame_and_zero_once_released():
    rot = Rotation.from_euler("z", 90, degrees=True).as_matrix()  # the TCP turned: a world offset reads rotated
    offset = np.array([[0.0, -0.05, 0.0]])  # book centre in the TCP frame at the start: 5 cm along world +x
    s = _state([0.05 + 0.004, 0.003, 0.0], [0.0, 0.0, 0.0], rot)
    assert in_hand_slip(s, s.tcp_rot, offset, np.array([True]))[0] == pytest.approx(0.005, abs=1e-12)
    assert in_hand_slip(s, s.tcp_rot, offset, np.array([False]))[0] == 0.0
    # The TCP and the book moving together is no slip.
    moved = _state([0.25, 0.1, 0.02], [0.2, 0.1, 0.02], rot)
    assert in_hand_slip(moved, moved.tcp_rot, offset, np.array([True]))[0] == pytest.approx(0.0, abs=1e-12)


def test_the_grasp_is_lost_just_past_drop_slip_m():
    cfg = make_cfg()
    th = FaultThresholds.from_cfg(cfg.env.fault)
    eye, offset = np.eye(3), np.array([[0.05, 0.0, 0.0]])
    for slip, lost in ((th.drop_slip_m - 1e-4, False), (th.drop_slip_m + 1e-4, True)):
        s = _state([0.05 + slip, 0.0, 0.12], [0.0, 0.0, 0.12], eye)  # the book resting on the board: not fallen
        assert abs(s.vertical[0]) < th.drop_below_m
        measured = in_hand_slip(s, s.tcp_rot, offset, np.array([True]))
        assert measured[0] == pytest.approx(slip, abs=1e-12)
        ends = terminations(s, np.array([True]), s.book_pos, 20.0, measured, np.array([True]), th)
        assert bool(ends.grasp_lost[0]) is lost


def _terms(slip_per_mm, prev_slip, slip):
    w = dict(make_cfg().env.reward)
    w["slip_per_mm"] = slip_per_mm
    s = _state([0.0, 0.0, 0.0], [-0.1, 0.0, 0.0], np.eye(3))
    z, one = np.zeros(1), np.ones(1, bool)
    return reward_terms(w, z, z, 0.1 * np.ones(1), s, z, ~one, ~one, np.zeros((1, 6)), np.array([slip - prev_slip]))


def test_slip_term_is_minus_its_weight_per_mm_of_growth_and_never_rewards_a_shrinking_slip():
    assert set(_terms(0.5, 0.0, 0.0)) == set(TERMS)
    assert _terms(0.5, 0.002, 0.006)["slip"][0] == pytest.approx(-0.5 * 4.0)
    assert _terms(0.5, 0.006, 0.002)["slip"][0] == 0.0  # sliding back (or release: slip 0) earns nothing
    assert _terms(0.0, 0.002, 0.006)["slip"][0] == 0.0  # the default weight: the paper's reward
    assert make_cfg().env.reward.slip_per_mm == 0.0


def test_results_keep_the_largest_in_hand_slip_of_the_episode():
    from bookrl.factory import make_task
    from bookrl.task.phase import PHASE_GRASPED
    from tests.test_env import rows_for

    cfg = make_cfg("env.num_envs=2", "env.num_workers=0")
    task = make_task(cfg, mode="nominal")
    try:
        task.reset(None, rows_for(cfg, 2))
        seen = np.zeros(2)
        for _ in range(60):
            task.step(np.zeros((2, 6)))
            grasped = task.phase == PHASE_GRASPED
            seen = np.maximum(seen, in_hand_slip(task.true_state, task.tcp_rot, task.slip.offset, grasped))
        assert np.all(seen > 0.0)  # a grasped book always moves a little in the hand
        np.testing.assert_allclose(task.metrics()["max_slip_mm"], seen * 1000.0, rtol=0, atol=1e-9)
    finally:
        task.close()


@pytest.mark.slow
def test_slip_trace_script_prints_each_condition_with_its_largest_slip_and_refuses_bad_ids_in_one_line():
    import subprocess
    import sys

    from bookrl.banks import REPO_ROOT

    def run(*args):
        cmd = [sys.executable, str(REPO_ROOT / "tools" / "slip_trace.py"), *args]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=REPO_ROOT)

    # the nominal Panda with fixed neighbours (the cheapest scene) on two conditions it seats (tests/golden, every
    # ISA); condition 0 it loses: its slip reaches drop_slip_m (30 mm), by how much depends on the CPU's rounding
    out = run("--bank", "controller_3mm", "--ids", "1,2", "+experiment=nominal", "env.num_workers=0")
    assert out.returncode == 0, out.stderr[-500:]
    heads = [line for line in out.stdout.splitlines() if line.startswith("controller_3mm #")]
    assert [h.split(":")[0] for h in heads] == ["controller_3mm #1", "controller_3mm #2"]
    for line in out.stdout.splitlines():
        if line.startswith("  slip mm"):
            slips = [float(x) for x in line.split(":")[1].split()]
            assert slips[0] == 0.0 and max(slips) < 30.0  # no slip at the start; the nominal holds the book
    bad = run("--bank", "controller_3mm", "--ids", "0,5000", "+experiment=nominal")
    last = bad.stderr.strip().splitlines()[-1]  # (after pybullet's build banner)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert last == "error: --ids [5000] not in bank 'controller_3mm' (conditions 0-1999)"
    bad = run("--bank", "controller_3mm", "--ids", "0", "--push", "1,0", "+experiment=nominal")
    last = bad.stderr.strip().splitlines()[-1]
    assert bad.returncode == 2 and last == "error: --push='1,0' not allowed; give 6 comma-separated numbers, e.g. 1,0,0,0,0,0"


def test_slip_trace_lowest_corner_is_zero_for_a_book_on_the_board_and_drops_with_pitch_as_the_geometry_says():
    from types import SimpleNamespace

    from scipy.spatial.transform import Rotation

    from bookrl.task.disturbance import lowest_corner_z

    size = np.array([[0.156, 0.03, 0.23], [0.156, 0.03, 0.23]])  # depth, thickness, height
    theta = np.radians(3.0)  # leading end down
    rot = np.stack([np.eye(3), Rotation.from_euler("y", theta).as_matrix()])
    pos = np.array([[0.0, 0.0, 0.115], [0.0, 0.0, 0.117]])
    low = lowest_corner_z(SimpleNamespace(book_pos=pos, book_rot=rot), size)
    expected = 0.117 - (0.078 * np.sin(theta) + 0.115 * np.cos(theta))
    np.testing.assert_allclose(low, [0.0, expected], atol=1e-12)
