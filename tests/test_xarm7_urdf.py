"""Tests for our own xArm7 + parallel-gripper URDF (urdf/ufactory_xarm7/xarm7.urdf)
and its robot config (conf/robot/xarm7.yaml)."""
import ctypes
import importlib.util
import math
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import pytorch_kinematics as pk
import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]
CFG = yaml.safe_load((ROOT / "conf/robot/xarm7.yaml").read_text())
URDF = ROOT / CFG["urdf"]
DT = 1.0 / 120.0
# TCP pose in the ready configuration: columns = TCP x, y, z axes in the world.
READY_POS = np.array([0.454, 0.0, 0.72])   # insertion pose at the shelf height (board top 0.60 m)
READY_ROT = np.array([[0.0, 0.0, 1.0],      # TCP axes in the world: approach +x, TCP x up (tcp_up_axis "+x")
                      [0.0, -1.0, 0.0],
                      [1.0, 0.0, 0.0]])
LO = torch.tensor(CFG["joint_lower"], dtype=torch.float64)
HI = torch.tensor(CFG["joint_upper"], dtype=torch.float64)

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
    names = {p.getJointInfo(body, i, physicsClientId=cid)[1].decode(): i
             for i in range(p.getNumJoints(body, physicsClientId=cid))}
    # link index == index of the joint whose child it is
    links = {p.getJointInfo(body, i, physicsClientId=cid)[12].decode(): i
             for i in range(p.getNumJoints(body, physicsClientId=cid))}
    return body, names, links


@pytest.fixture(scope="module")
def chain():
    with open(URDF) as f:
        return pk.build_serial_chain_from_urdf(f.read(), CFG["tcp_link"]).to(dtype=torch.float64)


def _rotvec(R):
    c = ((torch.trace(R) - 1.0) / 2.0).clamp(-1.0, 1.0)
    th = torch.acos(c)
    v = torch.stack([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return v * (0.5 if th < 1e-9 else th / (2.0 * torch.sin(th)))


def dls_ik(chain, q, pos, rot, iters=300, lam=0.05):
    """Damped least squares on position + orientation, clamped to the config limits."""
    q = torch.as_tensor(q, dtype=torch.float64).clone()
    pos = torch.as_tensor(pos, dtype=torch.float64)
    rot = torch.as_tensor(rot, dtype=torch.float64)
    for _ in range(iters):
        T = chain.forward_kinematics(q).get_matrix()[0]
        e = torch.cat([pos - T[:3, 3], _rotvec(rot @ T[:3, :3].T)])
        if e.norm() < 1e-8:
            break
        J = chain.jacobian(q)[0]
        dq = J.T @ torch.linalg.solve(J @ J.T + lam ** 2 * torch.eye(6, dtype=torch.float64), e)
        q = torch.clamp(q + dq, LO, HI)
    return q


def _tcp_pose(chain, q):
    T = chain.forward_kinematics(torch.as_tensor(q, dtype=torch.float64)).get_matrix()[0].numpy()
    return T[:3, 3], T[:3, :3]


def _axis_errors_deg(R, R_ref):
    return [math.degrees(math.acos(np.clip(R[:, i] @ R_ref[:, i], -1.0, 1.0))) for i in range(3)]


def _hold_arm(body, names, cid):
    arm = [names[j] for j in CFG["arm_joints"]]
    for j, q in zip(arm, CFG["ready_q"]):
        p.resetJointState(body, j, q, physicsClientId=cid)
    p.setJointMotorControlArray(body, arm, p.POSITION_CONTROL, targetPositions=CFG["ready_q"],
                                forces=CFG["joint_max_force"], physicsClientId=cid)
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
    assert gen.main(["--check"]) == 0          # the script's own check agrees with the committed files


def test_generator_check_flags_a_changed_file(tmp_path):
    """Positive control for --check: a URDF edited by hand is reported (exit status 1)."""
    gen = _generator()
    out = tmp_path / "xarm7.urdf"
    gen.main(["--out", str(out)])
    out.write_text(out.read_text().replace('xyz="0 0 0.267"', 'xyz="0 0 0.268"'))
    assert gen.main(["--out", str(out), "--check"]) == 1


def test_config_keys():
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


def test_loads_clean_and_holds_ready(sim, capfd):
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
    qs = [s[0] for s in p.getJointStates(body, list(range(p.getNumJoints(body, physicsClientId=sim))),
                                         physicsClientId=sim)]
    pos = p.getLinkState(body, tcp, computeForwardKinematics=True, physicsClientId=sim)[4]
    assert np.all(np.isfinite(qs)) and np.all(np.isfinite(pos))
    assert np.allclose([qs[j] for j in arm], CFG["ready_q"], atol=1e-2)
    assert np.linalg.norm(np.array(pos) - READY_POS) < 5e-3


def test_fk_matches_pybullet(sim, chain):
    assert chain.get_joint_parameter_names() == CFG["arm_joints"]
    body, names, links = _load(sim)
    arm = [names[j] for j in CFG["arm_joints"]]
    tcp = links[CFG["tcp_link"]]
    rng = np.random.default_rng(0)
    lo, hi = np.array(CFG["joint_lower"]), np.array(CFG["joint_upper"])
    for _ in range(20):
        q = rng.uniform(lo, hi)
        for j, v in zip(arm, q):
            p.resetJointState(body, j, v, physicsClientId=sim)
        st = p.getLinkState(body, tcp, computeForwardKinematics=True, physicsClientId=sim)
        R_pb = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        pos, R = _tcp_pose(chain, q)
        assert np.linalg.norm(pos - np.array(st[4])) < 1e-5
        ang = math.acos(np.clip((np.trace(R_pb.T @ R) - 1.0) / 2.0, -1.0, 1.0))
        assert ang < 1e-5


def test_ready_q_pose(chain):
    q = np.array(CFG["ready_q"])
    assert np.all(q >= np.array(CFG["joint_lower"])) and np.all(q <= np.array(CFG["joint_upper"]))
    pos, R = _tcp_pose(chain, q)
    assert np.linalg.norm(pos - READY_POS) < 5e-3
    assert max(_axis_errors_deg(R, READY_ROT)) < 1.0


@pytest.mark.parametrize("x", [0.45, 0.62])
@pytest.mark.parametrize("y", [-0.2, 0.0, 0.2])
def test_pre_insertion_reachable(chain, x, y):
    target = np.array([x, y, 0.72])
    q = dls_ik(chain, CFG["ready_q"], target, READY_ROT)
    assert torch.all(q >= LO) and torch.all(q <= HI)
    pos, R = _tcp_pose(chain, q)
    assert np.linalg.norm(pos - target) < 1e-3
    assert max(_axis_errors_deg(R, READY_ROT)) < 1.0


def test_gripper_gear_and_hold_box(sim):
    body, names, links = _load(sim)
    p.setTimeStep(DT, physicsClientId=sim)
    _hold_arm(body, names, sim)
    left, right = (names[j] for j in CFG["finger_joints"])
    for j in (left, right):
        p.resetJointState(body, j, 0.03, physicsClientId=sim)
    # Gear coupling: with both finger axes opening for +q, gearRatio=-1 makes q_right follow q_left.
    c = p.createConstraint(body, left, body, right, jointType=p.JOINT_GEAR, jointAxis=[1, 0, 0],
                           parentFramePosition=[0, 0, 0], childFramePosition=[0, 0, 0], physicsClientId=sim)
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
    p.setJointMotorControl2(body, left, p.POSITION_CONTROL, targetPosition=0.0,
                            force=CFG["finger_force_n"], physicsClientId=sim)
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
