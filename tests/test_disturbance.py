"""Facts about neighbour disturbance and the two success verdicts (bookrl.task.verdict).

A movable neighbour knocked off the board or toppled fails the episode (neighbour_disturbed) however well
the book is seated; the gap as it ends up is the original slot while the neighbours stand where they
started; with fixed neighbours the task's verdict and the paper's agree by construction.
"""

import numpy as np
import pytest
import torch

from bookrl import banks
from bookrl.env import BookInsertionEnv
from bookrl.episodes import run_episodes
from bookrl.evaluation import summarise
from bookrl.factory import make_task
from bookrl.scenario import sample_scenarios, take
from bookrl.task.disturbance import (
    DisturbanceThresholds,
    NeighboursNow,
    disturbed,
    gap_margin,
    original_faces,
    slot_frame_faces,
)
from bookrl.task.slot_frame import task_state
from bookrl.task.success import FAILURE_MODES, MODE_INDEX, SuccessCheck, SuccessThresholds, classify, evaluate_success
from bookrl.task.verdict import Verdicts
from tests.conftest import make_cfg

CFG = make_cfg("+experiment=nominal")
SUCCESS_TH = SuccessThresholds.from_cfg(CFG.env.success)
DIST_TH = DisturbanceThresholds.from_cfg(CFG.env.disturbance)


def make(mode, n=1):
    cfg = make_cfg("+experiment=nominal", f"env.num_envs={n}", "env.num_workers=0", f"env.neighbours={mode}")
    return cfg, make_task(cfg)


def easy_rows(cfg, n=1):
    """Unperturbed conditions at 3 mm: the nominal seats the book with fixed and with movable neighbours."""
    return sample_scenarios(cfg.env, 7, n, 0.003, 0.0, "broad", 7)


def run_episode(task, rows, after_reset=None):
    """One scene's episode on the task itself; after_reset(task) may move bodies first. Returns the last info."""
    task.reset(None, rows)
    if after_reset is not None:
        after_reset(task)
    for _ in range(task.max_steps):
        _, _, _, terminated, truncated, info = task.step(np.zeros((task.n, 6)))
        if terminated[0] or truncated[0]:
            return info
    raise AssertionError("the episode did not end")


def far_neighbour(task):
    """(client, body) of the dynamic neighbour at the row end away from the slot."""
    scene = task.pool.local.scenes[0]
    j = 0 if task.slot_index[0] >= 5 else len(scene.shelf.dynamic) - 1
    return scene.c, scene.shelf.dynamic[j]


# ------------------------------------------------------------------ disturbance


def test_neighbour_knocked_off_the_board_fails_a_seated_book_and_lands_on_the_floor():
    cfg, task = make("dynamic")
    task.max_steps = 300  # success at step ~200; the paper's verdict is never reached, so both episodes run to this timeout
    try:
        rows = easy_rows(cfg)
        info = run_episode(task, rows)  # control: this condition succeeds with the neighbours left alone
        assert info["success"][0] and task.metrics()["neighbours_knocked_off"][0] == 0
        assert info["steps"][0] < 300  # the row is the step the verdict was reached at, not the run-on for the paper's

        def knock_off(task):
            c, b = far_neighbour(task)
            pos, quat = c.getBasePositionAndOrientation(b)
            c.resetBasePositionAndOrientation(b, [1.0, pos[1], pos[2]], quat)  # behind the shelf, in the air

        info = run_episode(task, rows, knock_off)
        m = task.metrics()
        assert FAILURE_MODES[info["failure_mode"][0]] == "neighbour_disturbed" and not info["success"][0]
        assert m["gap_margin_mm"][0] >= 0  # the book itself is seated inside the gap
        assert m["neighbours_knocked_off"][0] == 1
        c, b = far_neighbour(task)
        assert c.getBasePositionAndOrientation(b)[0][2] < float(cfg.env.shelf.floor_z_m) + 0.2  # it lies on the floor
        assert m["neighbour_disp_mm"][0] < 1500  # under 1.5 m, not the tens of metres of a fall without a floor
    finally:
        task.close()


def test_toppled_neighbour_is_detected_and_a_leaning_one_is_not():
    cfg, task = make("dynamic")
    try:
        task.reset(None, easy_rows(cfg))
        scene = task.pool.local.scenes[0]
        c, b = far_neighbour(task)
        pos = c.getBasePositionAndOrientation(b)[0]
        out = np.zeros(task.L.size)
        for tilt_deg, toppled in ((30.0, True), (10.0, False)):
            c.resetBasePositionAndOrientation(b, pos, c.getQuaternionFromEuler([np.radians(tilt_deg), 0, 0]))
            scene.read(out)
            tilt = out[task.L.neigh_tilt]
            assert np.degrees(tilt) == pytest.approx(tilt_deg, abs=1e-6)
            assert out[task.L.neigh_off] == 0  # tilted in place: still on the board
            assert disturbed(np.array([tilt]), np.array([0.0]), DIST_TH)[0] == toppled
    finally:
        task.close()


def test_disturbance_thresholds():
    th = DisturbanceThresholds(topple_tilt_deg=20.0)
    tilt = np.radians([0.0, 19.9, 20.1, 0.0])
    off = np.array([0, 0, 0, 1])
    np.testing.assert_array_equal(disturbed(tilt, off, th), [False, False, True, True])
    # a displacement limit (env.disturbance.max_displacement_mm) adds "pushed away"; none by default
    disp = np.array([0.004, 0.002, 0.0, 0.0])
    np.testing.assert_array_equal(disturbed(tilt, off, th, disp), [False, False, True, True])
    limited = DisturbanceThresholds(topple_tilt_deg=20.0, max_displacement_mm=3.0)
    np.testing.assert_array_equal(disturbed(tilt, off, limited, disp), [True, False, True, True])
    assert DIST_TH.max_displacement_mm is None


def test_a_bad_displacement_limit_is_refused_in_one_line():
    from bookrl.config_schema import validate
    from bookrl.errors import BookRLError

    with pytest.raises(BookRLError, match="max_displacement_mm"):
        validate(make_cfg("env.disturbance.max_displacement_mm=-2"))
    limited = DisturbanceThresholds.from_cfg(make_cfg("env.disturbance.max_displacement_mm=5").env.disturbance)
    assert limited.max_displacement_mm == 5.0


def test_neighbour_disturbed_ranks_after_the_book_failures_and_before_the_rest():
    f = {"rear_inside": np.array([True]), "lead_deep": np.array([True])}
    one, zero = np.array([True]), np.array([False])

    def mode(success=zero, fault=zero, drop=zero, lost=zero, released=one, hit=one):
        return FAILURE_MODES[classify(success, fault, drop, lost, released, np.array([0.12]), f, 0.09, hit)[0]]

    assert mode(drop=one) == "dropped" and mode(lost=one) == "grasp_lost" and mode(fault=one) == "physics_fault"
    assert mode() == "neighbour_disturbed" and mode(released=zero) == "neighbour_disturbed"
    assert mode(hit=zero) == "misaligned"
    assert MODE_INDEX["success"] == 0 and FAILURE_MODES[-2:] == ("neighbour_disturbed", "penetrated")  # appended


# ------------------------------------------------------------------ the two verdicts


def _random_state(n, seed=0):
    rng = np.random.default_rng(seed)
    from scipy.spatial.transform import Rotation

    quat = Rotation.from_euler("zyx", rng.uniform(-0.2, 0.2, (n, 3))).as_quat()
    pos = np.stack([rng.uniform(0.6, 0.8, n), rng.uniform(-0.01, 0.01, n), rng.uniform(0.6, 0.75, n)], 1)
    size = np.tile([0.156, 0.034, 0.236], (n, 1))
    s = task_state(pos, quat, pos, np.tile(np.eye(3), (n, 1, 1)), np.tile([0.62, 0.0, 0.6], (n, 1)), size)
    return s, size


def test_final_gap_margin_in_the_original_slot_is_the_papers_lateral_margin():
    s, size = _random_state(64)
    width = np.full(64, 0.037)
    paper = evaluate_success(s, np.ones(64, bool), width, np.full(64, 0.2), SUCCESS_TH)
    margin = gap_margin(s, size, original_faces(width), SUCCESS_TH.lateral_tolerance_m)
    np.testing.assert_allclose(margin, paper.values["lateral_margin_m"], atol=1e-12)
    np.testing.assert_array_equal(margin >= 0, paper.flags["lateral_inside"])


def test_gap_faces_of_neighbours_where_they_start_are_the_original_slot_bounds():
    cfg, task = make("dynamic", n=2)
    try:
        task.reset(None, easy_rows(cfg, 2))
        faces = slot_frame_faces(task.state[:, task.L.gap_faces], task.slot_origin)
        want = original_faces(task.slot_width)
        np.testing.assert_allclose(faces[:, :, 3:], want[:, :, 3:], atol=1e-12)  # normals into the gap
        offset = lambda f: np.sum(f[:, :, :3] * f[:, :, 3:], axis=-1)  # noqa: E731  (the plane: n . x = offset)
        np.testing.assert_allclose(offset(faces), offset(want), atol=1e-9)
    finally:
        task.close()


def _check(all_ok, lateral_margin):
    flags = {"all": np.array(all_ok), "lateral_inside": np.array(lateral_margin) >= 0}
    for k in ("released", "rear_inside", "lead_deep", "vertical_ok", "yaw_ok", "upright_ok"):
        flags[k] = np.array(all_ok) | ~flags["lateral_inside"]
    return SuccessCheck(flags, {"lateral_margin_m": np.array(lateral_margin, dtype=float)})


def test_static_verdicts_are_one_and_dynamic_ones_see_the_gap_and_the_neighbours():
    s, size = _random_state(2)
    hold = SUCCESS_TH.hold_updates
    zero, no = np.zeros(2), np.zeros(2, bool)
    static = Verdicts(2, False, SUCCESS_TH, DIST_TH)
    for _ in range(hold):  # no overlap: the task's bound (env.success.max_overlap_mm) never binds here
        v = static.update(_check([True, False], [0.001, -0.001]), s, size, NeighboursNow(zero, zero, zero, None), no, zero)
    np.testing.assert_array_equal(v.success, [True, False])
    np.testing.assert_array_equal(v.success, v.success_paper)
    # Dynamic: the book is outside the original slot but inside the moved gap (scene 0), or seated while a
    # neighbour toppled (scene 1)
    dyn = Verdicts(2, True, SUCCESS_TH, DIST_TH)
    now = NeighboursNow(zero, np.radians([0.0, 45.0]), zero, original_faces(np.array([0.2, 0.2])))  # a wide gap
    paid = np.zeros(2, int)
    for step in range(hold):
        v = dyn.update(_check([False, True], [-0.001, 0.001]), s, size, now, no, zero)
        paid += v.newly
        dyn.freeze(v.newly, {"x": np.full(2, float(step))}, np.full(2, step))
    np.testing.assert_array_equal(v.success, [True, False])
    np.testing.assert_array_equal(v.success_paper, [False, True])
    np.testing.assert_array_equal(v.disturbed, [False, True])
    # scene 0 runs on for the paper's verdict; scene 1 cannot succeed any more and its paper verdict is in
    np.testing.assert_array_equal(v.decided, [False, True])
    for _ in range(hold):  # now scene 0 meets the paper's criteria too
        v = dyn.update(_check([True, True], [0.001, 0.001]), s, size, now, no, zero)
        paid += v.newly
        assert v.success[0]  # reached once, stays reached
    assert v.success_paper[0] and v.decided[0]
    np.testing.assert_array_equal(paid, [1, 0])  # the success bonus is paid once
    # scene 0's row is the step its verdict was reached at; scene 1's is live
    np.testing.assert_array_equal(dyn.judged_metrics({"x": np.array([9.0, 9.0])})["x"], [hold - 1, 9.0])
    np.testing.assert_array_equal(dyn.judged_steps(np.array([20, 20])), [hold - 1, 20])


@pytest.mark.slow
def test_with_fixed_neighbours_both_verdicts_agree_on_bank_rows():
    cfg, task = make("static", n=8)
    try:
        rows = take(banks.load("controller_3mm", cfg.env, 7)[0], slice(0, 8))
        results = run_episodes(BookInsertionEnv(task), lambda td: td.set("action", torch.zeros(8, 6)), rows)
        assert [r["success"] for r in results] == [r["success_paper"] for r in results]
        assert any(r["success"] for r in results) and not all(r["success"] for r in results)  # both verdicts seen
        assert [r["gap_margin_mm"] for r in results] == [r["lateral_margin_mm"] for r in results]
        assert all(r["neighbour_disp_mm"] == 0 and r["neighbours_knocked_off"] == 0 for r in results)
    finally:
        task.close()


NOT_MEASURED = {k: float("nan") for k in ("lateral_overlap_mm", "vertical_overlap_mm", "peak_force_n")}


def test_summary_reports_both_rates():
    rows = [
        {"success": s, "success_paper": p, "failure_mode": "success" if s else "misaligned", **NOT_MEASURED}
        for s, p in ((True, True), (True, False), (False, True), (False, True))
    ]
    out = summarise(rows, "nominal", "panda", "b", 3.0, 1.0, 1.0, "results.csv")
    assert out["success_rate"] == 0.5 and out["success_rate_paper"] == 0.75
