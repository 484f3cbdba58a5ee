"""Tests for our own xArm7 + parallel-gripper URDF (urdf/ufactory_xarm7/xarm7.urdf)
and its robot config (conf/robot/xarm7.yaml). FK against PyBullet and the IK, for both robots,
are in test_kinematics.py."""

import ctypes
import importlib.util
import math
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import pytorch_kinematics as pk
import yaml
from omegaconf import OmegaConf

from bookrl.kinematics import Kinematics
from bookrl.robot import robot_from_cfg

ROOT = Path(__file__).resolve().parents[1]
CFG = yaml.safe_load((ROOT / "conf/robot/xarm7.yaml").read_text())
URDF = ROOT / CFG["urdf"]
DT = 1.0 / 120.0
# TCP pose in the ready configuration: columns = TCP x, y, z axes in the world.
READY_POS = np.array([0.454, 0.0, 0.72])  # insertion pose at the shelf height (board top 0.60 m)
READY_ROT = np.array(
    [
        [0.0, 0.0, 1.0],  # TCP axes in the world: approach +x, TCP x up (tcp_up_axis "+x")
        [0.0, -1.0, 0.0],
        [1.0, 0.0, 0.0],
    ]
)

_libc = ctypes.CDLL(None)


def _flush_c_stdio():
    """PyBullet prints through C stdio, which is block-buffered when fd 1 is not a tty."""
    _libc.fflush(None)


def _complaints(text):
    lines = [ln for ln in text.splitlines() if "pybullet build time" not in ln]
    return [ln for ln in lines if "warning" in ln.lower() or "error" in ln.lower() or "unknown" in ln.lower()]


@pytest.fixture
def sim():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def _load(cid):
    body = p.loadURDF(str(URDF), CFG["base_position"], useFixedBase=True, physicsClientId=cid)
    names = {
        p.getJointInfo(body, i, physicsClientId=cid)[1].decode(): i for i in range(p.getNumJoints(body, physicsClientId=cid))
    }
    # link index == index of the joint whose child it is
    links = {
        p.getJointInfo(body, i, physicsClientId=cid)[12].decode(): i for i in range(p.getNumJoints(body, physicsClientId=cid))
    }
    return body, names, links


def _axis_errors_deg(R, R_ref):
    return [math.degrees(math.acos(np.clip(R[:, i] @ R_ref[:, i], -1.0, 1.0))) for i in range(3)]


def _hold_arm(body, names, cid):
    arm = [names[j] for j in CFG["arm_joints"]]
    for j, q in zip(arm, CFG["ready_q"]):
        p.resetJointState(body, j, q, physicsClientId=cid)
    p.setJointMotorControlArray(
        body, arm, p.POSITION_CONTROL, targetPositions=CFG["ready_q"], forces=CFG["joint_max_force"], physicsClientId=cid
    )
    return arm


def _generator():
    """urdf/ufactory_xarm7/generate.py, imported from its path (the folder is not a package)."""
    spec = importlib.util.spec_from_file_location("xarm7_generate", URDF.parent / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_regenerating_reproduces_committed_files(tmp_path):
    """Regenerating the xArm7 URDF from its committed parameters reproduces the committed file byte for byte
    (and the finger-pad mesh it names)."""
    gen = _generator()
    out = tmp_path / "xarm7.urdf"
    assert gen.main(["--out", str(out)]) == 0
    assert out.read_bytes() == URDF.read_bytes()
    assert (tmp_path / "finger_pad.obj").read_bytes() == (URDF.parent / "finger_pad.obj").read_bytes()
    assert gen.main(["--check"]) == 0  # the script's own check agrees with the committed files


def test_generator_check_flags_a_changed_file(tmp_path):
    """Positive control for --check: a URDF edited by hand is reported (exit status 1)."""
    gen = _generator()
    out = tmp_path / "xarm7.urdf"
    gen.main(["--out", str(out)])
    out.write_text(out.read_text().replace('xyz="0 0 0.267"', 'xyz="0 0 0.268"'))
    assert gen.main(["--out", str(out), "--check"]) == 1


def test_config_has_seven_values_per_arm_joint_and_two_finger_joints():
    assert CFG["name"] == "xarm7"
    for key in ("joint_lower", "joint_upper", "joint_max_velocity", "joint_max_force", "ready_q"):
        assert len(CFG[key]) == len(CFG["arm_joints"]) == 7, key
    assert CFG["finger_joints"] == ["left_finger_joint", "right_finger_joint"]


def test_capture_sees_pybullet_warnings(sim, tmp_path, capfd):
    """Positive control: our fd-level capture does catch the URDF parser's warnings."""
    bad = tmp_path / "bad.urdf"
    bad.write_text('<?xml version="1.0"?><robot name="bad"><link name="a"/></robot>')
    capfd.readouterr()
    p.loadURDF(str(bad), physicsClientId=sim)
    _flush_c_stdio()
    out, err = capfd.readouterr()
    assert _complaints(out + err)


def test_urdf_loads_without_warnings_and_holds_the_ready_pose(sim, capfd):
    capfd.readouterr()
    body, names, links = _load(sim)
    with open(URDF) as f:
        pk.build_chain_from_urdf(f.read())
    _flush_c_stdio()
    out, err = capfd.readouterr()
    assert _complaints(out + err) == []

    for n in CFG["arm_joints"] + CFG["finger_joints"]:
        assert n in names
    assert CFG["tcp_link"] in links
    p.setGravity(0, 0, -9.81, physicsClientId=sim)
    p.setTimeStep(DT, physicsClientId=sim)
    arm = _hold_arm(body, names, sim)
    tcp = links[CFG["tcp_link"]]
    for _ in range(120):
        p.stepSimulation(physicsClientId=sim)
    qs = [s[0] for s in p.getJointStates(body, list(range(p.getNumJoints(body, physicsClientId=sim))), physicsClientId=sim)]
    pos = p.getLinkState(body, tcp, computeForwardKinematics=True, physicsClientId=sim)[4]
    assert np.all(np.isfinite(qs)) and np.all(np.isfinite(pos))
    assert np.allclose([qs[j] for j in arm], CFG["ready_q"], atol=1e-2)
    assert np.linalg.norm(np.array(pos) - READY_POS) < 5e-3


def test_ready_q_puts_the_tcp_at_the_insertion_pose_within_the_limits():
    q = np.array(CFG["ready_q"])
    assert np.all(q >= np.array(CFG["joint_lower"])) and np.all(q <= np.array(CFG["joint_upper"]))
    pos, R = (v[0] for v in Kinematics(robot_from_cfg(OmegaConf.create(CFG)), damping=0.02).fk(q[None]))
    assert np.linalg.norm(pos - READY_POS) < 5e-3
    assert max(_axis_errors_deg(R, READY_ROT)) < 1.0


def test_gear_closes_both_fingers_together_and_the_torque_hold_keeps_a_box(sim):
    body, names, links = _load(sim)
    p.setTimeStep(DT, physicsClientId=sim)
    _hold_arm(body, names, sim)
    left, right = (names[j] for j in CFG["finger_joints"])
    for j in (left, right):
        p.resetJointState(body, j, 0.03, physicsClientId=sim)
    # Gear coupling: with both finger axes opening for +q, gearRatio=-1 makes q_right follow q_left.
    c = p.createConstraint(
        body,
        left,
        body,
        right,
        jointType=p.JOINT_GEAR,
        jointAxis=[1, 0, 0],
        parentFramePosition=[0, 0, 0],
        childFramePosition=[0, 0, 0],
        physicsClientId=sim,
    )
    p.changeConstraint(c, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=sim)

    # 34 mm cube between the pads, 15 mm behind the TCP; gravity off while closing.
    tcp = links[CFG["tcp_link"]]
    st = p.getLinkState(body, tcp, computeForwardKinematics=True, physicsClientId=sim)
    R = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
    box_pos = np.array(st[4]) - 0.015 * R[:, 2]
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.017] * 3, physicsClientId=sim)
    box = p.createMultiBody(0.1, col, basePosition=box_pos.tolist(), physicsClientId=sim)

    # Close by position control on the left finger only: the gear must drive the right one.
    p.setJointMotorControl2(body, right, p.VELOCITY_CONTROL, force=0, physicsClientId=sim)
    p.setJointMotorControl2(body, left, p.POSITION_CONTROL, targetPosition=0.0, force=CFG["finger_force_n"], physicsClientId=sim)
    for _ in range(30):
        p.stepSimulation(physicsClientId=sim)
    ql, qr = (p.getJointState(body, j, physicsClientId=sim)[0] for j in (left, right))
    assert abs(ql - qr) < 1e-3
    assert abs(ql - 0.017) < 2e-3 and abs(qr - 0.017) < 2e-3

    # Torque hold against gravity for 1 s (negative = closing for both fingers).
    for j in (left, right):
        p.setJointMotorControl2(body, j, p.VELOCITY_CONTROL, force=0, physicsClientId=sim)
    p.setGravity(0, 0, -9.81, physicsClientId=sim)
    start = np.array(p.getBasePositionAndOrientation(box, physicsClientId=sim)[0])
    for _ in range(120):
        for j in (left, right):
            p.setJointMotorControl2(body, j, p.TORQUE_CONTROL, force=-CFG["finger_force_n"], physicsClientId=sim)
        p.stepSimulation(physicsClientId=sim)
    end = np.array(p.getBasePositionAndOrientation(box, physicsClientId=sim)[0])
    assert np.all(np.isfinite(end))
    assert np.linalg.norm(end - start) < 3e-3
