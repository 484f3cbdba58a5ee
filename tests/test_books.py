"""Facts about book variation (env.book.randomize / the books_3mm bank): sizes, masses and frictions
come from the documented ranges, each scene builds the row's book, grasps it at the same rear-face
offset, seats it by its own depth, and the nominal controller inserts such books."""

import numpy as np
import pytest

from bookrl import banks
from bookrl.factory import make_task
from bookrl.scenario import sample_scenarios
from bookrl.task.success import FAILURE_MODES
from tests.conftest import make_cfg, run_to_end


def test_random_books_come_from_the_ranges_and_leave_the_rest_of_the_row_alone():
    cfg = make_cfg()
    r = cfg.env.book.ranges
    rows = sample_scenarios(cfg.env, 21, 300, 0.003, 1.0, "broad", 7, random_book=True)
    fixed = sample_scenarios(cfg.env, 21, 300, 0.003, 1.0, "broad", 7)
    size = rows["book_size"]
    for col, key in enumerate(("depth_m", "thickness_m", "height_m")):
        lo, hi = r[key]
        assert lo <= size[:, col].min() and size[:, col].max() <= hi
        assert np.ptp(size[:, col]) > 0.8 * (hi - lo)  # the range is really used
    density = rows["book_mass"] / np.prod(size, axis=1)
    assert r.density_kg_m3[0] <= density.min() and density.max() <= r.density_kg_m3[1]
    assert r.lateral_friction[0] <= rows["book_friction"].min() and rows["book_friction"].max() <= r.lateral_friction[1]
    # Target gap = this book's thickness + the clearance, exactly.
    np.testing.assert_allclose(rows["gaps"][np.arange(300), rows["slot_index"]], size[:, 1] + 0.003, rtol=0, atol=1e-15)
    # The book draws come last: shelf and perturbations equal the fixed-book rows, which keep the default book.
    for key in ("slot_index", "neigh_thickness", "p_lateral", "e_yaw", "joint_noise"):
        np.testing.assert_array_equal(rows[key], fixed[key])
    b = cfg.env.book
    assert np.all(fixed["book_size"] == [b.depth_m, b.thickness_m, b.height_m])
    # env.book.randomize=true is the same draw as random_book=True.
    cfg_r = make_cfg("env.book.randomize=true")
    np.testing.assert_array_equal(sample_scenarios(cfg_r.env, 21, 5, 0.003, 1.0, "broad", 7)["book_size"], size[:5])


def test_books_bank_has_varied_books_and_the_other_banks_the_default_one():
    cfg = make_cfg("env.book.randomize=true")  # frozen banks ignore the env switch: the recipe decides
    books = banks.generate("books_3mm", cfg.env, 7, dict(banks.RECIPES["books_3mm"], n=20))
    assert len(np.unique(books["book_size"][:, 1])) == 20
    easy = banks.generate("easy_5mm", cfg.env, 7)
    assert banks.content_hash(easy) == banks.read_manifest()["easy_5mm"]["sha256"]


def extreme_books(cfg):
    """Unperturbed, 5 mm clearance, the smallest and the largest book of the ranges."""
    r = cfg.env.book.ranges
    rows = sample_scenarios(cfg.env, 13, 2, 0.005, 0.0, "broad", 7, random_book=True)
    rows["book_size"][:] = [[r.depth_m[0], r.thickness_m[0], r.height_m[0]], [r.depth_m[1], r.thickness_m[1], r.height_m[1]]]
    rows["book_mass"][:] = [0.3, 1.2]
    slots = rows["slot_index"]
    rows["gaps"][np.arange(2), slots] = rows["book_size"][:, 1] + 0.005
    return rows


SOFT = ("env=soft", "env.success.max_overlap_mm=null")  # the model these grasp facts were measured on


def test_each_scene_builds_grasps_and_seats_its_own_book():
    cfg = make_cfg(*SOFT, "+experiment=nominal", "env.num_envs=2", "env.num_workers=0")
    rows = extreme_books(cfg)
    task = make_task(cfg)
    try:
        task.reset(None, rows)
        assert len(task.pool.local.scenes) == 2
        for scene, size, mass in zip(task.pool.local.scenes, rows["book_size"], rows["book_mass"]):
            shape = scene.c.getCollisionShapeData(scene.book, -1)[0]
            if shape[2] == scene.c.GEOM_BOX:  # env.contact.box_contacts=box: the box's own dimensions
                np.testing.assert_allclose(np.array(shape[3]), size, rtol=0, atol=1e-9)
            else:  # sat_hull (the default): the hull's vertex extents, as Bullet reports them (within 0.04 mm)
                v = np.array(scene.c.getMeshData(scene.book, -1)[1])
                np.testing.assert_allclose(v.max(0) - v.min(0), size, rtol=0, atol=1e-4)
            assert scene.c.getDynamicsInfo(scene.book, -1)[0] == pytest.approx(mass)
        # The rear face is the configured distance behind the TCP whatever the book's depth.
        s = task.true_state
        rear_behind_tcp = s.tcp_pos[:, 0] - s.rear_depth
        np.testing.assert_allclose(rear_behind_tcp, cfg.env.grasp.rear_face_behind_tcp_m, atol=1.5e-3)
        # Seated: the rear face where the default book's would be.
        np.testing.assert_allclose(
            task.seat_depth - rows["book_size"][:, 0], cfg.env.seat_depth_m - cfg.env.book.depth_m, rtol=0, atol=1e-12
        )
        modes, _, err = run_to_end(task, rows)
    finally:
        task.close()
    assert all(FAILURE_MODES[m] == "success" for m in modes), [FAILURE_MODES[m] for m in modes]
    assert np.all(err["rear_depth_mm"] > -cfg.env.success.rear_outside_max_m * 1000)


def test_the_tasks_plain_config_view_samples_the_same_rows_as_the_hydra_config():
    from bookrl.configview import ConfigView

    cfg = make_cfg("env.book.randomize=true")
    view = ConfigView.of(cfg.env)
    assert view.shelf.mouth_x_m == cfg.env.shelf.mouth_x_m and view["book"].get("randomize") is True
    with pytest.raises(TypeError):
        view["seat_depth_m"] = 0.0
    a = sample_scenarios(cfg.env, 5, 20, 0.003, 1.0, "broad", 7)
    b = sample_scenarios(view, 5, 20, 0.003, 1.0, "broad", 7)
    assert banks.content_hash(a) == banks.content_hash(b)


def test_a_books_episode_does_not_depend_on_the_book_before_it():
    """A new size rebuilds the book body and the pristine snapshot; made from a used world, that
    snapshot once carried the previous episode into the next (measured 34 % -> 9 % nominal success)."""
    cfg = make_cfg("+experiment=nominal", "env.num_envs=1", "env.num_workers=0")
    rows = sample_scenarios(cfg.env, 17, 2, 0.003, 1.0, "broad", 7, random_book=True)
    one = [{k: v[i : i + 1] for k, v in rows.items()} for i in range(2)]
    task = make_task(cfg)

    def play(r, steps=90):
        task.reset(None, r)
        for _ in range(steps):
            task.step(task.nominal() * 0.0)  # zero residual: the nominal controller
        return task.state.copy()

    try:
        first = play(one[0])
        play(one[1])  # another book in between
        again = play(one[0])
    finally:
        task.close()
    np.testing.assert_array_equal(first, again)


# ------------------------------------------------------------------ books the gripper holds


def test_a_hold_limit_redraws_only_the_books_above_it_and_the_deployment_banks_train_and_evaluate_on_one_limit():
    import math

    from bookrl.errors import BookRLError
    from bookrl.scenario import hold_torque_per_mu

    cfg = make_cfg()
    rear = cfg.env.grasp.rear_face_behind_tcp_m

    def score(rows):
        return hold_torque_per_mu(
            rows["book_mass"], rows["book_size"][:, 0], rows["book_friction"], rows["g_depth"], rows["g_vertical"], rear
        )

    free = sample_scenarios(cfg.env, 31, 300, 0.003, 1.0, "broad", 7, random_book=True, hold_limit_nm=math.inf)
    held = sample_scenarios(cfg.env, 31, 300, 0.003, 1.0, "broad", 7, random_book=True, hold_limit_nm=0.85)
    assert score(held).max() <= 0.85 < score(free).max()
    under = score(free) <= 0.85
    assert 0.2 < 1 - under.mean() < 0.6  # the unrestricted ranges hold many books the limit excludes
    for key in free:  # a row whose first book is under the limit is the row without one
        np.testing.assert_array_equal(held[key][under], free[key][under], err_msg=key)
    for key in ("slot_index", "neigh_thickness", "p_lateral", "g_depth", "joint_noise"):  # only books change
        np.testing.assert_array_equal(held[key], free[key], err_msg=key)
    # The deployment experiment trains on the books its banks evaluate on; null (the default) keeps every book.
    assert make_cfg("+experiment=deployment").env.book.max_hold_torque_per_mu_nm == banks.XARM7_HOLD_LIMIT_NM
    for name in ("deploy_xarm7_3mm", "deploy_xarm7_3p84mm", "deploy_xarm7_3p84mm_b", "deploy_xarm7_3p84mm_c"):
        assert banks.RECIPES[name]["book_hold_limit_nm"] == banks.XARM7_HOLD_LIMIT_NM
    assert cfg.env.book.max_hold_torque_per_mu_nm is None
    env = make_cfg("env.book.randomize=true").env
    np.testing.assert_array_equal(sample_scenarios(env, 31, 20, 0.003, 1.0, "broad", 7)["book_mass"], free["book_mass"][:20])
    with pytest.raises(BookRLError, match="no book of env.book.ranges under it"):
        sample_scenarios(cfg.env, 31, 3, 0.003, 1.0, "broad", 7, random_book=True, hold_limit_nm=0.01)


def test_the_xarm7_gripper_holds_books_under_the_limit_at_rest_and_loses_books_far_above_it():
    _xarm7_hold(SOFT)


def test_the_xarm7_gripper_holds_books_under_the_limit_at_rest_on_the_default_physics():
    # the arm servoed under the default drive's torque caps, as in an episode
    _xarm7_hold(())


def _xarm7_hold(physics):
    import math

    from bookrl.analysis.grasp import HELD_MAX_SLIP_MM, hold_slip
    from bookrl.scenario import hold_torque_per_mu, stack_rows, take

    cfg = make_cfg(*physics, "+experiment=deployment", "controller=nominal", "env.num_workers=0")
    rear = cfg.env.grasp.rear_face_behind_tcp_m
    free = sample_scenarios(cfg.env, 3008, 80, 0.003, 1.0, "broad", 7, random_book=True, hold_limit_nm=math.inf)
    s = hold_torque_per_mu(
        free["book_mass"], free["book_size"][:, 0], free["book_friction"], free["g_depth"], free["g_vertical"], rear
    )
    limit = banks.XARM7_HOLD_LIMIT_NM
    heavy = np.flatnonzero(s > 1.3 * limit)[:3]  # far above the limit
    near = np.argsort(np.where(s <= limit, s, -1.0))[-3:]  # the hardest books under it
    assert len(heavy) == 3 and np.all(s[near] <= limit) and s[near].min() > 0.8 * limit
    rows = stack_rows([take(free, int(i)) for i in [*heavy, *near]])
    slip_mm = hold_slip(cfg, rows, seconds=1.5)[0] * 1000
    assert np.all(slip_mm[3:] < HELD_MAX_SLIP_MM), slip_mm
    assert np.all(slip_mm[:3] > HELD_MAX_SLIP_MM), slip_mm
