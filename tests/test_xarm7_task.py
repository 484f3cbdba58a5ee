"""Facts about the insertion task on the second embodiment (UFactory xArm7, conf/robot/xarm7.yaml)."""

import numpy as np
import pytest

from bookrl.factory import make_task
from bookrl.kinematics import rotation_error
from bookrl.robot import tool_rotation
from bookrl.scenario import sample_scenarios
from bookrl.task.success import FAILURE_MODES
from tests.conftest import make_cfg, run_to_end

LIMITED = [1, 3, 5]  # J2, J4, J6: the joints whose range is narrower than +-2 pi


@pytest.fixture(scope="module")
def task():
    cfg = make_cfg("robot=xarm7", "+experiment=nominal", "env.num_envs=2", "env.num_workers=0")
    t = make_task(cfg)  # solves the start-pose IK table across the row; raises if unreachable
    yield cfg, t
    t.close()


def test_start_pose_table_reaches_the_whole_row_continuously_well_inside_the_limits(task):
    cfg, t = task
    assert t.robot.name == "xarm7" and t.start_pose.table_q.shape == (61, 7)
    lo, hi = t.robot.joint_lower, t.robot.joint_upper
    margin = np.minimum(t.start_pose.table_q - lo, hi - t.start_pose.table_q)
    assert margin.min() > 0.5, margin.min(0)
    # continuous across the row: neighbouring table entries (10 mm apart) differ little
    assert np.abs(np.diff(t.start_pose.table_q, axis=0)).max() < 0.1
    pos, rot = t.kin.fk(t.start_pose.table_q)
    np.testing.assert_allclose(pos[:, 1], t.start_pose.table_y, atol=1e-4)
    assert np.abs(rotation_error(rot, np.tile(tool_rotation(t.robot), (61, 1, 1)))).max() < 1e-3


def test_nominal_inserts_a_book_from_within_limits_on_an_easy_condition(task):
    cfg, t = task
    rows = sample_scenarios(cfg.env, 7, 2, 0.005, 0.0, "broad", 7)  # centred, unperturbed, 5 mm clearance
    t.reset(None, rows)
    q0 = t.state[:, t.L.q].copy()
    lo, hi = t.robot.joint_lower, t.robot.joint_upper
    assert np.all(q0 > lo) and np.all(q0 < hi)  # the pre-insertion pose is within the limits ...
    assert np.minimum(q0 - lo, hi - q0)[:, LIMITED].min() > 0.5  # ... and well inside them
    assert np.all(np.abs(t.opening() - 0.034 / (2 * t.robot.finger_max_m)) < 0.05)  # book held between the pads
    modes, steps, err = run_to_end(t, rows)
    assert [FAILURE_MODES[m] for m in modes] == ["success", "success"], (modes, err)
    assert np.all(steps < t.max_steps)
    assert np.all(err["lead_depth_mm"] >= 144.8) and np.all(np.abs(err["yaw_deg"]) < 8)
