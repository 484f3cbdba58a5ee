"""Facts about the robot models and the batched IK (bookrl.kinematics), for both robots."""

import numpy as np
import pybullet as p
import pytest
from omegaconf import OmegaConf
from scipy.spatial.transform import Rotation

from bookrl.config import CONF_DIR
from bookrl.kinematics import Kinematics, rotation_error
from bookrl.robot import robot_from_cfg, tool_rotation

_CONTROL = OmegaConf.load(CONF_DIR / "env" / "default.yaml").control
IK_DAMPING, START_IK_DAMPING = float(_CONTROL.ik_damping), float(_CONTROL.start_ik_damping)  # as configured


@pytest.fixture(scope="module", params=["panda", "xarm7"])
def robot(request):
    return robot_from_cfg(OmegaConf.load(CONF_DIR / "robot" / f"{request.param}.yaml"))


def insertion_targets():
    """TCP positions of the insertion pose across the shelf (x: depth of the start pose, y: along the row)."""
    xs, ys = np.meshgrid([0.45, 0.55, 0.62, 0.64], [-0.25, -0.2, 0.0, 0.2, 0.25])
    return np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.72)], 1)


def within_limits(robot, q):
    return bool(np.all(q >= robot.joint_lower) and np.all(q <= robot.joint_upper))


def test_fk_matches_pybullet(robot):
    kin = Kinematics(robot, IK_DAMPING)
    assert kin.chain.get_joint_parameter_names() == list(robot.arm_joints)
    c = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(robot.urdf_path, robot.base_position, useFixedBase=True, physicsClientId=c)
        names = {
            p.getJointInfo(body, j, physicsClientId=c)[1].decode(): j for j in range(p.getNumJoints(body, physicsClientId=c))
        }
        # link index == index of the joint whose child it is
        links = {
            p.getJointInfo(body, j, physicsClientId=c)[12].decode(): j for j in range(p.getNumJoints(body, physicsClientId=c))
        }
        rng = np.random.default_rng(0)
        q = rng.uniform(robot.joint_lower, robot.joint_upper, (20, robot.dof))
        pos, rot = kin.fk(q)
        for i in range(len(q)):
            for name, v in zip(robot.arm_joints, q[i]):
                p.resetJointState(body, names[name], v, physicsClientId=c)
            ls = p.getLinkState(body, links[robot.tcp_link], computeForwardKinematics=True, physicsClientId=c)
            np.testing.assert_allclose(pos[i], ls[4], atol=1e-6)
            R = np.array(p.getMatrixFromQuaternion(ls[5])).reshape(3, 3)
            np.testing.assert_allclose(rot[i], R, atol=1e-6)
    finally:
        p.disconnect(c)


def test_ik_reaches_insertion_poses_within_limits(robot):
    kin = Kinematics(robot, IK_DAMPING)
    target = insertion_targets()
    rot = np.tile(tool_rotation(robot), (len(target), 1, 1))
    q, pos_err, rot_err = kin.solve(
        np.tile(robot.ready_q, (len(target), 1)), target, rot, iterations=100, damping=START_IK_DAMPING
    )
    assert np.all(pos_err < 1e-4) and np.all(rot_err < 1e-3)
    assert within_limits(robot, q)
    # the reported errors are those of the returned joints
    pos, R = kin.fk(q)
    np.testing.assert_allclose(pos_err, np.linalg.norm(target - pos, axis=1), atol=1e-12)
    np.testing.assert_allclose(rot_err, np.linalg.norm(rotation_error(R, rot), axis=1), atol=1e-12)


def test_ik_toward_an_unreachable_target_stays_within_joint_limits(robot):
    kin = Kinematics(robot, IK_DAMPING)
    target = np.array([[2.0, 0.0, 0.72]])  # beyond reach
    q, pos_err, _ = kin.solve(robot.ready_q[None], target, tool_rotation(robot)[None], iterations=50, damping=START_IK_DAMPING)
    assert pos_err[0] > 0.5
    assert within_limits(robot, q)


def test_repeated_dls_steps_converge_to_a_reachable_pose_and_never_leave_the_joint_limits(robot):
    """The controller's own step (default damping), iterated from the ready pose toward insertion poses."""
    kin = Kinematics(robot, IK_DAMPING)
    target = insertion_targets()
    rot = np.tile(tool_rotation(robot), (len(target), 1, 1))
    q = np.tile(robot.ready_q, (len(target), 1))
    for _ in range(30):
        pos, R, J = kin.fk_jacobian(q)
        q = kin.dls_step(q, pos, R, J, target, rot)
        assert within_limits(robot, q)
    pos, R = kin.fk(q)
    assert np.linalg.norm(target - pos, axis=1).max() < 1e-6
    assert np.linalg.norm(rotation_error(R, rot), axis=1).max() < 1e-6


def test_one_dls_step_removes_most_of_a_small_pose_error(robot):
    """A target 2 mm / 1 deg away (the size of one control increment): one step cuts the error by over 80 %."""
    kin = Kinematics(robot, IK_DAMPING)
    rng = np.random.default_rng(0)
    n = 16
    q = np.clip(np.tile(robot.ready_q, (n, 1)) + rng.uniform(-0.2, 0.2, (n, robot.dof)), robot.joint_lower, robot.joint_upper)
    pos, R, J = kin.fk_jacobian(q)
    target_pos = pos + rng.normal(0.0, 0.002, (n, 3))
    target_rot = Rotation.from_rotvec(rng.normal(0.0, np.radians(1.0), (n, 3))).as_matrix() @ R

    def pose_error(pos_, rot_):
        return np.linalg.norm(np.concatenate([target_pos - pos_, rotation_error(rot_, target_rot)], 1), axis=1)

    before = pose_error(pos, R)
    q1 = kin.dls_step(q, pos, R, J, target_pos, target_rot)
    after = pose_error(*kin.fk(q1))
    assert np.all(before > 1e-3) and np.all(after < 0.2 * before)
    assert within_limits(robot, q1)


def test_dls_step_toward_the_current_pose_does_not_move(robot):
    kin = Kinematics(robot, IK_DAMPING)
    rng = np.random.default_rng(1)
    q = np.clip(np.tile(robot.ready_q, (4, 1)) + rng.uniform(-0.1, 0.1, (4, robot.dof)), robot.joint_lower, robot.joint_upper)
    pos, R, J = kin.fk_jacobian(q)
    np.testing.assert_allclose(kin.dls_step(q, pos, R, J, pos, R), q, rtol=0, atol=1e-12)


def test_rotation_error_is_axis_angle():
    a = Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix()
    delta = np.array([0.02, -0.05, 0.01])
    b = Rotation.from_rotvec(delta).as_matrix() @ a
    np.testing.assert_allclose(rotation_error(a[None], b[None])[0], delta, atol=1e-9)
