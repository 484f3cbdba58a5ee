"""Contact fidelity: the probe measures what the geometry says, measuring changes nothing, and the
physics facts a clearance result rests on (one of them does not hold yet: strict xfail)."""

import numpy as np
import pytest

from bookrl import banks
from bookrl.configview import ConfigView
from bookrl.factory import make_task
from bookrl.robot import robot_from_cfg
from bookrl.scenario import take
from bookrl.shelf import NEIGHBOUR_DTYPE
from bookrl.sim.scene import BookScene
from tests.conftest import make_cfg, run_to_end


def _scene(*overrides):
    cfg = make_cfg(*overrides)
    return BookScene(robot_from_cfg(cfg.robot), ConfigView.of(cfg.env).plain()), cfg


def _one_neighbour(scene, cfg):
    """A single static neighbour at the mouth whose slot-side face is the plane y = 0 (book side y < 0)."""
    sh = cfg.env.shelf
    neigh = np.zeros(11, NEIGHBOUR_DTYPE)
    for j in range(11):
        neigh[j] = (5.0, 5.0 + j, 1.0, 0.03, 0.25, -5.0)  # unused: far away
    neigh[0] = (sh.mouth_x_m, 0.0, 1.0, 0.03, 0.25, sh.board_top_z_m)
    scene.restore(scene.book_size)
    scene.shelf.place_neighbours(neigh)


@pytest.mark.parametrize("box_contacts", ["box", "sat_hull"])
@pytest.mark.parametrize("lateral_mm,vertical_mm", [(0.5, 0.0), (0.0, 0.3), (1.2, 0.4)])
def test_probe_reports_the_geometric_overlap(lateral_mm, vertical_mm, box_contacts):
    """Also with the book and neighbour boxes as polyhedral hulls: the same geometry, the same overlap."""
    scene, cfg = _scene(f"env.contact.box_contacts={box_contacts}")
    try:
        _one_neighbour(scene, cfg)
        t, h = scene.book_size[1], scene.book_size[2]
        sh = cfg.env.shelf
        pos = [sh.mouth_x_m + 0.1, -t / 2 + lateral_mm / 1000, sh.board_top_z_m + h / 2 - vertical_mm / 1000]
        scene.c.resetBasePositionAndOrientation(scene.book, pos, [0, 0, 0, 1])
        scene.c.performCollisionDetection()
        scene.probe.reset()
        scene.probe.sample()
        assert scene.probe.lateral_m * 1000 == pytest.approx(lateral_mm, abs=1e-4)
        # a hull book on the box board (GJK, not face clipping) reads 0.023 mm shallow (measured; lateral is exact)
        tol_mm = 1e-4 if box_contacts == "box" else 0.03
        assert scene.probe.vertical_m * 1000 == pytest.approx(vertical_mm, abs=tol_mm)
    finally:
        scene.close()


@pytest.mark.parametrize("box_contacts,far_end_rows", [("box", False), ("sat_hull", True)])
def test_only_hull_boxes_have_a_contact_row_at_the_far_end_before_it_touches(box_contacts, far_end_rows):
    """A book turned so that its near end is 0.2 mm into a neighbour and its far end 0.5 mm short of it:
    the box-box detector makes rows for the penetrating end only (the far end can cross the gap within a
    step with nothing to stop it); face clipping of the hulls adds rows at the far end, at +0.5 mm."""
    scene, cfg = _scene(f"env.contact.box_contacts={box_contacts}")
    try:
        _one_neighbour(scene, cfg)
        d, t, h = scene.book_size
        sh = cfg.env.shelf
        pos = [sh.mouth_x_m + 0.1, -t / 2 - 0.00015, sh.board_top_z_m + h / 2 + 0.002]
        yaw = 0.0007 / d  # the far end 0.7 mm farther from the face than the near end
        scene.c.resetBasePositionAndOrientation(scene.book, pos, scene.c.getQuaternionFromEuler([0, 0, yaw]))
        scene.c.performCollisionDetection()
        depths_mm = [pt[8] * 1000 for pt in scene.c.getContactPoints(bodyA=scene.book) if abs(pt[7][1]) > 0.7]
        assert min(depths_mm) == pytest.approx(-0.2, abs=1e-3)
        assert any(dist == pytest.approx(0.5, abs=1e-3) for dist in depths_mm) == far_end_rows, depths_mm
    finally:
        scene.close()


def test_probe_ignores_the_robot_and_keeps_the_episode_maximum():
    scene, cfg = _scene()
    try:
        _one_neighbour(scene, cfg)
        t, h = scene.book_size[1], scene.book_size[2]
        sh = cfg.env.shelf
        for lateral_mm in (0.8, 0.2):  # deeper first: the maximum stays
            pos = [sh.mouth_x_m + 0.1, -t / 2 + lateral_mm / 1000, sh.board_top_z_m + h / 2 + 0.01]
            scene.c.resetBasePositionAndOrientation(scene.book, pos, [0, 0, 0, 1])
            scene.c.performCollisionDetection()
            scene.probe.sample()
        assert scene.probe.lateral_m * 1000 == pytest.approx(0.8, abs=1e-4)
        # the book pushed into the robot's hand, away from the shelf: robot contacts are not shelf contacts
        scene.probe.reset()
        scene.robot_body.reset_joints(scene.robot.ready_q, 0.0)
        tcp = scene.c.getLinkState(scene.robot_body.body, scene.robot_body.tcp_idx)[4]
        scene.c.resetBasePositionAndOrientation(scene.book, tcp, [0, 0, 0, 1])
        scene.c.performCollisionDetection()
        assert any(pt[2] == scene.robot_body.body for pt in scene.c.getContactPoints(bodyA=scene.book))
        scene.probe.sample()
        assert scene.probe.lateral_m == 0.0 and scene.probe.vertical_m == 0.0 and scene.probe.force_n == 0.0
    finally:
        scene.close()


def _states(*overrides, steps=150):
    cfg = make_cfg("env.num_envs=3", "env.num_workers=0", *overrides)
    rows, _ = banks.load("clearance_1mm", cfg.env, 7)
    task = make_task(cfg, mode="nominal")
    try:
        task.reset(None, take(rows, slice(0, 3)))
        out = []
        for _ in range(steps):
            task.step(np.zeros((3, 6)))
            out.append(task.state.copy())
        return np.stack(out), task.metrics()
    finally:
        task.close()


def test_measuring_contacts_changes_nothing():
    # the measurement alone: the paper's verdict and no overlap reward, which would need it
    paper = ("env.success.max_overlap_mm=null", "env.reward.overlap_per_mm=0")
    on, err_on = _states(*paper)
    off, err_off = _states(*paper, "env.contact.metrics=false")
    L = slice(0, on.shape[2] - 3)  # everything but the contact maxima
    np.testing.assert_array_equal(on[:, :, L], off[:, :, L])
    assert np.all(np.isfinite(err_on["lateral_overlap_mm"])) and np.all(np.isnan(err_off["lateral_overlap_mm"]))
    # at 1 mm clearance the nominal touches the neighbours within 150 steps: the maxima are measured
    assert err_on["lateral_overlap_mm"].max() > 0.0 and err_on["peak_force_n"].max() > 0.0


def test_static_maximal_bodies_are_bit_identical_with_box_contacts():
    """The fixed shelf as rigid bodies instead of multibodies changes nothing with box contacts (the soft model; with
    sat_hull hulls the two body kinds take different contact paths in Bullet, and the trajectories differ)."""
    soft = ("env=soft", "env.success.max_overlap_mm=null")
    a, _ = _states(*soft)
    b, _ = _states(*soft, "env.contact.static_maximal=false")
    np.testing.assert_array_equal(a, b)


def _zero_perturbation_rows(cfg, k=1):
    rows, _ = banks.load("perturbation_0p0", cfg.env, 7)
    return take(rows, slice(0, k))


def test_book_pushed_sideways_into_a_neighbour_overlaps_it_by_at_most_0p2_mm():
    """The largest lateral push the controller can command (residual a_y = +1 on the nominal, the
    commanded pose leading by up to max_lead_m) with the book 40 mm deep in a 3 mm slot."""
    cfg = make_cfg("+experiment=residual", "env.num_envs=1", "env.num_workers=0")
    task = make_task(cfg)
    try:
        task.reset(None, _zero_perturbation_rows(cfg))
        for _ in range(240):
            a = np.zeros((1, 6))
            if task.true_state.lead_depth[0] > 0.04:
                a[0, 0], a[0, 1] = -1.0, 1.0  # hold the depth, push sideways with everything the action allows
            task.step(a)
        overlap_mm = task.metrics()["lateral_overlap_mm"][0]
        assert overlap_mm > 0.05  # it did press on the neighbour
        assert overlap_mm <= 0.2
    finally:
        task.close()


def _thicker_book_episode():
    """The nominal on a book 1 mm thicker than its gap (gap = thickness - 1 mm), perfectly aligned, 300 steps:
    (cfg, failure-mode index, final metrics)."""
    cfg = make_cfg("env.num_envs=1", "env.num_workers=0")
    rows = _zero_perturbation_rows(cfg)
    k = int(rows["slot_index"][0])
    rows["gaps"][0, k] = rows["book_size"][0, 1] - 0.001
    task = make_task(cfg, mode="nominal")
    try:
        codes, _, err = run_to_end(task, rows, max_steps=300)
    finally:
        task.close()
    return cfg, int(codes[0]), err


@pytest.mark.xfail(
    strict=True,
    reason="the hull contacts and the 15 N servo stop a book 1 mm thicker than its gap 18 mm in, not at the "
    "mouth (1.4 mm overlap, 231 N peak; the soft model let it 146 mm deep); fails loudly once contacts hold",
)
def test_book_thicker_than_the_gap_does_not_enter():
    """Interference of 1 mm, perfectly aligned: rigid neighbours must stop it at the mouth (the 4 mm rounded
    spines let the leading edge just start in)."""
    _, _, err = _thicker_book_episode()
    assert err["lead_depth_mm"][0] < 10.0


def test_a_book_thicker_than_the_gap_is_never_a_success():
    """What the physics still lets in (the xfail above), the task verdict refuses: the overlap it needs to get
    in is far above env.success.max_overlap_mm, so the episode ends as anything but a success."""
    cfg, code, err = _thicker_book_episode()
    assert code != 0
    assert err["lateral_overlap_mm"][0] > cfg.env.success.max_overlap_mm


@pytest.mark.slow
def test_evaluate_reports_overlap_and_force_per_row_and_over_the_run(tmp_path):
    import csv
    import json
    import subprocess
    import sys

    cmd = [
        sys.executable,
        "-m",
        "bookrl.evaluate",
        "+experiment=nominal",
        "eval.bank=clearance_1mm",
        "eval.n=3",
        "env.num_envs=3",
        "env.num_workers=0",
        "eval.progress=false",
        f"hydra.run.dir={tmp_path}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    with open(tmp_path / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    overlaps = sorted(float(r["lateral_overlap_mm"]) for r in rows)
    assert summary["overlap_mm"]["max"] == pytest.approx(overlaps[-1], abs=1e-3)
    assert summary["overlap_mm"]["median"] == pytest.approx(overlaps[1], abs=1e-3)
    assert set(summary["peak_force_n"]) == {"median", "p90", "max"} and summary["peak_force_n"]["max"] > 0
    assert "vertical_overlap_mm" in summary and all(float(r["peak_force_n"]) >= 0 for r in rows)
    # the task's verdict: no success deeper than the bound; the paper's verdict beside it
    assert all(float(r["lateral_overlap_mm"]) <= 0.5 for r in rows if r["success"] == "True")
    assert summary["success_rate"] == pytest.approx(sum(r["success"] == "True" for r in rows) / len(rows))
    assert summary["success_rate_paper"] == pytest.approx(sum(r["success_paper"] == "True" for r in rows) / len(rows))
    assert summary["success_rate"] <= summary["success_rate_paper"]


def test_the_default_physics_is_the_soft_model_with_the_measured_levers():
    """The default contact model is the soft one (env=soft, every earlier figure) with the levers measured in
    experiments/contact_fidelity/notes.md as B at 240 Hz / 15 iterations, the three release rules (docs/physics.md) and the
    overlap penalty."""
    from omegaconf import OmegaConf

    levers = [
        "env.contact.box_contacts=sat_hull",
        "env.contact.book_stiffness=1e6",
        "env.contact.book_damping=5e3",
        "env.control.drive.gravity_compensation=true",
        "env.control.drive.wrench_limit=[15,15,15,1,1,1]",
        "env.control.drive.torque_floor_nm=0.5",
        "env.physics_hz=240",
        "env.solver_iterations=15",
        "env.control.stuck_release.enabled=true",
        "env.control.release_ceiling.enabled=true",
        "env.control.release_at_rest=true",
        "env.reward.overlap_per_mm=10.0",
    ]
    default = OmegaConf.to_container(make_cfg().env, resolve=True)
    assert default == OmegaConf.to_container(make_cfg("env=soft", *levers).env, resolve=True)
    assert default != OmegaConf.to_container(make_cfg("env=soft").env, resolve=True)
