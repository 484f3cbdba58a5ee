"""Facts about env.observation.book_pose (bookrl/task/book_pose.py): `from_tcp` gives the observation and the
nominal controller the book pose the paper's hardware has (measured TCP + the grasp transform of the reset,
frozen after release), blind to in-hand slip; success, failure and reward stay on the true pose; `true` is
what it always was."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bookrl.config_schema import validate
from bookrl.errors import BookRLError
from bookrl.factory import make_task
from bookrl.scenario import sample_scenarios
from bookrl.task.book_pose import PerceivedBook, book_in_tcp, book_pose_mode
from bookrl.task.phase import PHASE_GRASPED, PHASE_POST
from bookrl.task.slot_frame import quat_to_rot, rot_to_quat
from tests.conftest import make_cfg

SMALL = ["+experiment=nominal", "env.num_envs=2", "env.num_workers=0"]
SLIP_M = 0.004  # book pushed this far along the approach axis inside the closed fingers


def make(book_pose: str):
    return make_task(make_cfg(*SMALL, f"env.observation.book_pose={book_pose}"))


def rows_of(cfg_env, scale=1.0, clearance_m=0.003):
    return sample_scenarios(cfg_env, 7, 2, clearance_m, scale, "broad", 7)


def in_hand(task, pos, quat):
    """Book position (k, 3) and axes in the TCP frame of every scene (world poses in)."""
    return book_in_tcp(pos, quat_to_rot(quat), task.tcp_pos, task.tcp_rot)


def displace_in_hand(task, shift_m: float):
    """Move every scene's book along its tool's approach axis, inside the grasp (fingers keep squeezing)."""
    for i, scene in enumerate(task.pool.local.scenes):
        pos, quat = scene.c.getBasePositionAndOrientation(scene.book)
        scene.c.resetBasePositionAndOrientation(scene.book, list(np.array(pos) + shift_m * task.tcp_rot[i][:, 2]), quat)


def test_book_pose_values_and_a_one_line_error_for_any_other():
    assert book_pose_mode(True) == "true" and book_pose_mode("true") == "true" and book_pose_mode("from_tcp") == "from_tcp"
    assert make_cfg().env.observation.book_pose is True  # the default: the behaviour before the key existed
    for bad, shown in (("maybe", "'maybe'"), (False, "false"), (1, "1")):
        with pytest.raises(BookRLError) as err:
            book_pose_mode(bad)
        assert str(err.value) == f"env.observation.book_pose={shown} not allowed; allowed: true, from_tcp"
    with pytest.raises(BookRLError, match=r"^env.observation.book_pose='sideways' not allowed; allowed: true, from_tcp$"):
        validate(make_cfg("env.observation.book_pose=sideways"), frozen_bank=False)
    validate(make_cfg("env.observation.book_pose=from_tcp"), frozen_bank=False)


def test_from_tcp_follows_the_tcp_rigidly_while_grasped_and_stays_put_after_release():
    rng = np.random.default_rng(0)
    rot = lambda k: Rotation.random(k, random_state=rng).as_matrix()  # noqa: E731
    tcp_pos, tcp_rot, book_pos, book_rot = rng.normal(size=(3, 3)), rot(3), rng.normal(size=(3, 3)), rot(3)
    book = PerceivedBook("from_tcp", 3)
    grasped = np.ones(3, bool)
    pos, quat = book(book_pos, rot_to_quat(book_rot), tcp_pos, tcp_rot, grasped, reset_idx=np.arange(3))
    np.testing.assert_allclose(pos, book_pos, atol=1e-12)  # at the hand-off: the measured pose itself
    np.testing.assert_allclose(quat_to_rot(quat), book_rot, atol=1e-12)
    # The hand moves (a rigid motion M): the reconstructed book moves with it; the book's own pose is not read.
    M_rot, M_pos = rot(1)[0], rng.normal(size=3)
    moved_pos, moved_rot = tcp_pos @ M_rot.T + M_pos, M_rot @ tcp_rot
    pos, quat = book(None, None, moved_pos, moved_rot, grasped)
    np.testing.assert_allclose(pos, book_pos @ M_rot.T + M_pos, atol=1e-12)
    np.testing.assert_allclose(quat_to_rot(quat), M_rot @ book_rot, atol=1e-12)
    # Robot 1 releases: its book stays where it was last reconstructed while the hand retreats.
    frozen = pos[1].copy()
    grasped[1] = False
    pos, _ = book(None, None, tcp_pos, tcp_rot, grasped)
    np.testing.assert_array_equal(pos[1], frozen)
    np.testing.assert_allclose(pos[[0, 2]], book_pos[[0, 2]], atol=1e-12)
    # true: the measured pose, passed through untouched.
    q = rot_to_quat(book_rot)
    out = PerceivedBook("true", 3)(book_pos, q, tcp_pos, tcp_rot, grasped)
    assert out[0] is book_pos and out[1] is q


def test_from_tcp_observation_and_nominal_equal_the_true_ones_at_reset():
    tasks = {m: make(m) for m in ("true", "from_tcp")}
    try:
        rows = rows_of(tasks["true"].cfg)  # full training range: grasp offsets and in-hand pitch included
        assert np.all(np.abs(rows["g_depth"]) > 0)
        obs = {m: t.reset(None, rows) for m, t in tasks.items()}
        np.testing.assert_allclose(obs["from_tcp"], obs["true"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(tasks["from_tcp"].nominal(), tasks["true"].nominal(), rtol=0, atol=1e-8)
    finally:
        for t in tasks.values():
            t.close()


def test_from_tcp_does_not_see_the_book_slip_in_the_hand_but_the_true_pose_does():
    tasks = {m: make(m) for m in ("true", "from_tcp")}
    try:
        rows = rows_of(tasks["true"].cfg)
        start = {}
        for m, t in tasks.items():
            t.reset(None, rows)
            start[m] = in_hand(t, t.state[:, t.L.book_pos], t.state[:, t.L.book_quat])[0]
            displace_in_hand(t, SLIP_M)
        obs = {m: t.step(np.zeros((t.n, 6)))[0] for m, t in tasks.items()}
        for m, t in tasks.items():
            true_in_hand = in_hand(t, t.state[:, t.L.book_pos], t.state[:, t.L.book_quat])[0]
            slip = np.linalg.norm(true_in_hand - start[m], axis=1)
            assert np.all(np.abs(slip - SLIP_M) < 0.5e-3), slip  # the grasp holds the displaced book
        ft = tasks["from_tcp"]
        seen_in_hand = book_in_tcp(ft.seen_book.pos, ft.seen_book.rot, ft.tcp_pos, ft.tcp_rot)[0]
        np.testing.assert_allclose(seen_in_hand, start["from_tcp"], atol=1e-9)  # the recorded grasp, unchanged
        # Observation: insertion depth (col 1) and tool-to-book along the approach (col 6, x of the slot
        # frame) differ by the slip; in from_tcp mode tool-to-book keeps its reset value.
        d_depth = (obs["true"][:, 1] - obs["from_tcp"][:, 1]) * 0.08
        assert np.all(np.abs(d_depth - SLIP_M) < 0.5e-3), d_depth
        tool_book_x = (obs["true"][:, 6] - obs["from_tcp"][:, 6]) * 0.25
        assert np.all(np.abs(tool_book_x - SLIP_M) < 0.5e-3), tool_book_x
        # The outcome side sees the slip in both modes: this step's command came from the state before the
        # slip (equal in both), so the two tasks' true states (metrics, success, reward) are the same.
        lead = {m: t.metrics()["lead_depth_mm"] for m, t in tasks.items()}
        np.testing.assert_allclose(lead["from_tcp"], lead["true"], rtol=0, atol=1e-6)
        assert np.all(ft.true_state.lead_depth - ft.seen_state.lead_depth > 0)
    finally:
        for t in tasks.values():
            t.close()


def _seated_in_true_slot(task):
    """World book pose seated in every scene's true slot: centred, on the board, leading face at the seat depth."""
    size = task.book_size
    x = task.slot_origin[:, 0] + task.seat_depth - size[:, 0] / 2
    pos = np.stack([x, task.slot_origin[:, 1], task.slot_origin[:, 2] + size[:, 2] / 2], 1)
    return pos, np.tile([0.0, 0.0, 0.0, 1.0], (task.n, 1))


def test_success_is_judged_on_the_true_pose_whatever_from_tcp_believes():
    task = make("from_tcp")
    try:
        rows = rows_of(task.cfg, scale=0.0, clearance_m=0.005)
        task.reset(None, rows)
        outside = task.state[:, task.L.book_pos].copy()  # before the mouth, where from_tcp last saw it
        task.ctrl.phase[:] = PHASE_POST  # released: the perceived pose is frozen from now on
        seated_pos, seated_quat = _seated_in_true_slot(task)
        # Scene 0: truly seated, perceived outside. Scene 1: truly outside, perceived seated.
        task.state[0, task.L.book_pos], task.state[0, task.L.book_quat] = seated_pos[0], seated_quat[0]
        task.seen_book.pos[1], task.seen_book.rot[1] = seated_pos[1], np.eye(3)
        task._kinematics()
        task.prev_book_pos[:] = task.true_state.book_pos  # no speed fault from the teleport
        for _ in range(task.thresholds.hold_updates):
            _, _, _, _, _, info = task._outcome(np.zeros((2, 6)))
        assert task.seen_state.lead_depth[0] < 0 < task.seen_state.lead_depth[1]  # what the robot believes
        np.testing.assert_array_equal(task.seen_book.pos[0], outside[0])
        assert info["success"].tolist() == [True, False]
    finally:
        task.close()


def test_nominal_seats_easy_books_with_from_tcp_and_the_released_book_stays_frozen():
    task = make("from_tcp")
    try:
        rows = rows_of(task.cfg, scale=0.0, clearance_m=0.005)
        task.reset(None, rows)
        frozen = [None] * task.n
        success, done = np.zeros(task.n, bool), np.zeros(task.n, bool)
        for _ in range(task.max_steps):
            grasped_before = task.phase == PHASE_GRASPED
            seen_before = task.seen_book.pos.copy()
            _, _, _, term, trunc, info = task.step(np.zeros((task.n, 6)))
            for i in np.flatnonzero(~done):
                if grasped_before[i] and task.phase[i] != PHASE_GRASPED:
                    frozen[i] = seen_before[i]  # the pose of the state on which release was requested
                if frozen[i] is not None:
                    np.testing.assert_array_equal(task.seen_book.pos[i], frozen[i])
            success |= info["success"] & ~done
            done |= term | trunc
            if done.all():
                break
        assert success.all() and all(f is not None for f in frozen)
        # The book was pushed home after release: the true pose moved on, the perceived one did not (scale 0:
        # the perceived slot frame is the true one).
        assert np.all(task.true_state.lead_depth - task.seen_state.lead_depth > 0.01)
    finally:
        task.close()


def test_the_deployment_experiment_trains_and_evaluates_under_the_hardware_conditions():
    """+experiment=deployment: xArm7, 20 Hz, movable neighbours, a new book per condition, the book
    pose from the TCP, the forward gate, evaluated on its own frozen bank; the residual starts as the nominal."""
    from bookrl import banks

    cfg = make_cfg("+experiment=deployment")
    assert (cfg.robot.name, cfg.env.control_hz, cfg.env.neighbours) == ("xarm7", 20, "dynamic")
    assert cfg.env.book.randomize and book_pose_mode(cfg.env.observation.book_pose) == "from_tcp"
    assert cfg.controller.mode == "residual" and cfg.eval.bank == cfg.train.eval_bank == "deploy_xarm7_3mm"
    assert cfg.env.control.forward_gate and not make_cfg("+experiment=residual").env.control.forward_gate
    for name in ("deploy_xarm7_3mm", "deploy_xarm7_3p84mm", "deploy_xarm7_3p84mm_b", "deploy_xarm7_3p84mm_c"):
        assert banks.RECIPES[name]["book_random"] and name in banks.read_manifest()
