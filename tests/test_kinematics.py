"""Facts about the robot model and the batched IK."""
import numpy as np
import pybullet as p
import pytest
from omegaconf import OmegaConf

from bookrl.cli import CONF_DIR
from bookrl.kinematics import Kinematics, rotation_error
from bookrl.robot import robot_from_cfg, tool_rotation


@pytest.fixture(scope="module")
def panda():
    return robot_from_cfg(OmegaConf.load(CONF_DIR / "robot" / "panda.yaml"))


def test_fk_matches_pybullet(panda):
    kin = Kinematics(panda, 0.02)
    c = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(panda.urdf_path, useFixedBase=True, physicsClientId=c)
        names = {p.getJointInfo(body, j, physicsClientId=c)[1].decode(): j for j in range(p.getNumJoints(body, physicsClientId=c))}
        links = {p.getJointInfo(body, j, physicsClientId=c)[12].decode(): j for j in range(p.getNumJoints(body, physicsClientId=c))}
        rng = np.random.default_rng(0)
        q = rng.uniform(panda.joint_lower, panda.joint_upper, (16, 7))
        pos, rot = kin.fk(q)
        for i in range(len(q)):
            for name, v in zip(panda.arm_joints, q[i]):
                p.resetJointState(body, names[name], v, physicsClientId=c)
            ls = p.getLinkState(body, links[panda.tcp_link], computeForwardKinematics=True, physicsClientId=c)
            np.testing.assert_allclose(pos[i], ls[4], atol=1e-6)
            R = np.array(p.getMatrixFromQuaternion(ls[5])).reshape(3, 3)
            np.testing.assert_allclose(rot[i], R, atol=1e-6)
    finally:
        p.disconnect(c)


def test_ik_reaches_insertion_poses_within_limits(panda):
    kin = Kinematics(panda, 0.02)
    xs, ys = np.meshgrid([0.45, 0.55, 0.64], [-0.25, 0.0, 0.25])
    target = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.72)], 1)
    rot = np.tile(tool_rotation(panda), (len(target), 1, 1))
    q, pos_err, rot_err = kin.solve(np.tile(panda.ready_q, (len(target), 1)), target, rot, iterations=100, damping=0.01)
    assert np.all(pos_err < 1e-4) and np.all(rot_err < 1e-3)
    assert np.all(q >= panda.joint_lower) and np.all(q <= panda.joint_upper)


def test_ik_clamps_unreachable_targets_to_limits(panda):
    kin = Kinematics(panda, 0.02)
    target = np.array([[2.0, 0.0, 0.72]])   # beyond reach
    q, pos_err, _ = kin.solve(panda.ready_q[None], target, tool_rotation(panda)[None], iterations=50, damping=0.01)
    assert pos_err[0] > 0.5
    assert np.all(q >= panda.joint_lower) and np.all(q <= panda.joint_upper)


def test_rotation_error_is_axis_angle():
    from scipy.spatial.transform import Rotation

    a = Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix()
    delta = np.array([0.02, -0.05, 0.01])
    b = Rotation.from_rotvec(delta).as_matrix() @ a
    np.testing.assert_allclose(rotation_error(a[None], b[None])[0], delta, atol=1e-9)
