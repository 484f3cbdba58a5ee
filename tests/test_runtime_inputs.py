"""The deployment runtime refuses what a robot would not survive (bookrl.runtime_checks): a bad robot state on any step,
a bad grasp transform on reset, a bad policy_meta.json or policy.pt on load. Each refusal is one BookRLError line naming
the field, its value and what is allowed; a refused step produces no command and changes nothing, so the next good
step commands what it would have without the bad one. Run on the shipped exports of policies/."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bookrl.errors import BookRLError
from bookrl.runtime import ResidualRuntime, RobotState, apply_delta

POLICIES = Path(__file__).resolve().parents[1] / "policies"
SHIPPED = POLICIES / "residual_stiff_ft2M_s2"  # book_pose true, stuck release, release ceiling, release at rest
FROM_TCP = POLICIES / "deployment_xarm7_f508k"  # book_pose from_tcp, the forward gate
BOOK = np.array([0.156, 0.034, 0.236])
T_SLOT = np.eye(4)
T_SLOT[:3, :3], T_SLOT[:3, 3] = Rotation.from_euler("z", 0.3).as_matrix(), (0.5, 0.1, 0.2)
GRASP = np.eye(4)  # the book in the TCP frame: 9 cm below the TCP, the TCP pointing down
GRASP[:3, :3], GRASP[:3, 3] = Rotation.from_euler("x", np.pi).as_matrix(), (0.0, 0.0, -0.09)


def load(folder=SHIPPED) -> ResidualRuntime:
    return ResidualRuntime.load(folder / "policy.pt", folder / "policy_meta.json")


def refused(call) -> str:
    """The one line a refused call raises (a BookRLError itself, not a subclass or another error)."""
    with pytest.raises(BookRLError) as err:
        call()
    assert err.type is BookRLError
    text = str(err.value)
    assert "\n" not in text and text == text.strip()
    return text


@pytest.fixture(scope="module")
def episode():
    """States of one closed-loop episode of the shipped policy (a rigid grasp, the TCP tracking its target with a
    little noise) up to 12 steps into its scripted release (past its opening, 9 steps at 60 Hz), and the commands
    the runtime gives them in turn."""
    rt, rng = load(), np.random.default_rng(0)
    book = np.eye(4)
    book[:3, :3], book[:3, 3] = Rotation.from_euler("zy", [0.02, 0.01]).as_matrix(), (-0.12, 0.004, 0.121)
    target = T_SLOT @ book @ np.linalg.inv(GRASP)
    T_tcp, states, cmds, release = target, [], [], None
    while release is None or len(states) < release + 12:
        assert len(states) < 300, "the shipped policy did not release"
        states.append(RobotState.from_world(T_tcp @ GRASP, T_tcp, T_SLOT, 0.4 + 0.01 * np.sin(len(states)), BOOK))
        cmds.append(rt.step(states[-1]))
        if cmds[-1].release_request:
            release, target = len(states) - 1, T_tcp
        target = apply_delta(target, cmds[-1].delta, T_SLOT)
        noise = np.eye(4)
        noise[:3, :3], noise[:3, 3] = Rotation.from_rotvec(rng.normal(0, 1e-3, 3)).as_matrix(), rng.normal(0, 2e-4, 3)
        T_tcp = target @ noise
    return states, cmds, release


def same(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b))


QUAT = "must be a unit xyzw quaternion (|q| = 1 within 0.001)"
PROPER = "must be a proper rotation (R^T R = I within 1e-05, det +1)"
POSITION = "must be 3 finite numbers, shape (3,): x, y, z (m)"
ROTATION = "must be finite, a rotation matrix of shape (3, 3) (axes as columns) or an xyzw quaternion of shape (4,)"
OPENING = "must be one finite number in [-0.5, 2.5] (the gripper opening: 0 closed .. 1 open)"
SIZE = "must be 3 finite numbers > 0, shape (3,): depth, thickness, height (m)"
# field -> bad value -> the line: (not finite, wrong shape, not numbers, no rotation, out of range, missing)
STATE_CASES = {
    "book_pos NaN": ("book_pos", [np.nan, 0.0, 0.1], f"RobotState.book_pos=[nan, 0, 0.1] not allowed; {POSITION}"),
    "tcp_pos inf": ("tcp_pos", [0.0, np.inf, 0.2], f"RobotState.tcp_pos=[0, inf, 0.2] not allowed; {POSITION}"),
    "opening NaN": ("opening", np.nan, f"RobotState.opening=nan not allowed; {OPENING}"),
    "tcp_pos shape": ("tcp_pos", np.zeros(4), f"RobotState.tcp_pos of shape (4,) not allowed; {POSITION}"),
    "book_rot shape": ("book_rot", np.zeros(3), f"RobotState.book_rot of shape (3,) not allowed; {ROTATION}"),
    "book_size shape": ("book_size", np.ones((3, 1)), f"RobotState.book_size of shape (3, 1) not allowed; {SIZE}"),
    "opening shape": ("opening", [0.3, 0.4], f"RobotState.opening of shape (2,) not allowed; {OPENING}"),
    "tcp_pos None": ("tcp_pos", None, f"RobotState.tcp_pos=null not allowed; {POSITION}"),
    "tcp_pos text": ("tcp_pos", "0 0 0", f"RobotState.tcp_pos='0 0 0' not allowed; {POSITION}"),
    "tcp_rot ragged": ("tcp_rot", [1, [2, 3]], f"RobotState.tcp_rot=[1, [2, 3]] not allowed; {ROTATION}"),
    "zero quaternion": ("tcp_rot", np.zeros(4), f"RobotState.tcp_rot=[0, 0, 0, 0] not allowed; {QUAT}; |q| = 0"),
    "short quaternion": ("book_rot", [0, 0, 0.5, 0.5], f"RobotState.book_rot=[0, 0, 0.5, 0.5] not allowed; {QUAT}; |q| = 0.7071"),
    "not orthonormal": (
        "book_rot",
        np.diag([1.0, 2.0, 1.0]),
        f"RobotState.book_rot=[[1, 0, 0], [0, 2, 0], [0, 0, 1]] not allowed; {PROPER}; max |R^T R - I| = 3, det 2",
    ),
    "reflection": (
        "tcp_rot",
        np.diag([1.0, 1.0, -1.0]),
        f"RobotState.tcp_rot=[[1, 0, 0], [0, 1, 0], [0, 0, -1]] not allowed; {PROPER}; max |R^T R - I| = 0, det -1",
    ),
    "opening above 1": ("opening", 3.0, f"RobotState.opening=3 not allowed; {OPENING}"),
    "opening below 0": ("opening", -0.6, f"RobotState.opening=-0.6 not allowed; {OPENING}"),
    "book size zero": ("book_size", [0.156, 0.0, 0.236], f"RobotState.book_size=[0.156, 0, 0.236] not allowed; {SIZE}"),
    "no book pose": ("book_pos", None, "RobotState has no book pose; book_pose true needs one"),
}


@pytest.mark.parametrize("case", list(STATE_CASES))
def test_a_bad_state_is_refused_in_one_line_and_the_next_good_step_commands_as_without_it(episode, case):
    """Refused in the scripted release (its timer counts every step) after a step of the policy's own release."""
    states, cmds, release = episode
    field, value, want = STATE_CASES[case]
    at = release + 3
    rt = load()
    for s in states[:at]:
        rt.step(s)
    before = (rt.steps, rt.phase, rt.phase_timer, rt.ctrl.stuck.count.copy(), rt.ctrl.stuck.depth.copy())
    assert refused(lambda: rt.step(replace(states[at], **{field: value}))) == want
    assert same(before, (rt.steps, rt.phase, rt.phase_timer, rt.ctrl.stuck.count, rt.ctrl.stuck.depth))
    for s, c in zip(states[at:], cmds[at:]):
        got = rt.step(s)
        assert same(got, c) and got[1:4] == c[1:4]


def test_the_episode_releases_and_replays_bit_for_bit(episode):
    states, cmds, release = episode
    rt = load()
    assert [rt.step(s) for s in states][release].release_request and cmds[release + 1].phase == 0.5
    rt = load()
    assert all(same(rt.step(s), c) for s, c in zip(states, cmds))


POSE = "must be a 4x4 pose: finite, rotation part proper (orthonormal, det +1), bottom row [0, 0, 0, 1]"
NAN_POSE = np.eye(4)
NAN_POSE[1, 3] = np.nan
STRETCHED = np.diag([1.0, 1.0, 1.1, 1.0])
TRANSPOSED = T_SLOT.T.copy()
# argument -> bad value -> the line
WORLD_CASES = {
    "T_tcp NaN": (
        "T_tcp",
        NAN_POSE,
        f"RobotState.from_world T_tcp=<array of shape (4, 4), 1 entries not finite, the first at (1, 3)> not allowed; {POSE}",
    ),
    "T_book shape": ("T_book", np.eye(3), f"RobotState.from_world T_book of shape (3, 3) not allowed; {POSE}"),
    "T_slot transposed": (
        "T_slot",
        TRANSPOSED,
        f"RobotState.from_world T_slot bottom row=[0.5, 0.1, 0.2, 1] not allowed; {POSE} (a transposed pose has the "
        "translation there)",
    ),
    "T_tcp stretched": (
        "T_tcp",
        STRETCHED,
        f"RobotState.from_world T_tcp rotation=[[1, 0, 0], [0, 1, 0], [0, 0, 1.1]] not allowed; {PROPER}; "
        "max |R^T R - I| = 0.21, det 1.1",
    ),
    "opening NaN": ("opening", math.nan, f"RobotState.opening=nan not allowed; {OPENING}"),
    "book_size negative": (
        "book_size",
        [0.156, -0.034, 0.236],
        f"RobotState.book_size=[0.156, -0.034, 0.236] not allowed; {SIZE}",
    ),
}


@pytest.mark.parametrize("case", list(WORLD_CASES))
def test_from_world_refuses_a_bad_pose_opening_or_size_in_one_line(case):
    arg, value, want = WORLD_CASES[case]
    good = {"T_book": GRASP, "T_tcp": np.eye(4), "T_slot": T_SLOT, "opening": 0.4, "book_size": BOOK}
    RobotState.from_world(**good)
    assert refused(lambda: RobotState.from_world(**{**good, arg: value})) == want


def test_a_bad_grasp_transform_is_refused_on_reset_and_the_runtime_keeps_waiting_for_one():
    rt = ResidualRuntime.load(FROM_TCP / "policy.pt", FROM_TCP / "policy_meta.json")
    state = RobotState(None, None, np.array([-0.3, 0.0, 0.2]), Rotation.from_euler("x", np.pi).as_matrix(), 0.4, BOOK)
    want = (
        f"reset book_in_tcp rotation=[[1, 0, 0], [0, 1, 0], [0, 0, 1.1]] not allowed; {PROPER}; max |R^T R - I| = 0.21, det 1.1"
    )
    assert refused(lambda: rt.reset(book_in_tcp=STRETCHED)) == want
    assert refused(lambda: rt.step(state)) == "policy book_pose from_tcp: reset(book_in_tcp=T) with the grasp transform first"
    rt.reset(book_in_tcp=GRASP)
    assert rt.step(state).gripper == "hold"


REQUIRED = "it is required (bookrl.export writes it)"
GATED = (
    "clip(nominal + policy, -1, 1); x <= nominal x while grasped, short of the mouth and outside the nominal's alignment gates"
)
# key -> value (None: the key removed) -> the line; rates, units, thresholds, modes, fusion, scales, required keys
META_CASES = {
    "control rate 0": ("rates.control_hz", 0, "rates.control_hz=0 not allowed; must be an integer >= 1 (Hz)"),
    "control rate -20": ("rates.control_hz", -20, "rates.control_hz=-20 not allowed; must be an integer >= 1 (Hz)"),
    "control rate 70": (
        "rates.control_hz",
        70,
        "rates.control_hz=70 not allowed; must be an integer >= 1 (Hz), dividing rates.physics_hz=240",
    ),
    "physics rate inf": ("rates.physics_hz", math.inf, "rates.physics_hz=inf not allowed; must be an integer >= 1 (Hz)"),
    "unit 1000 m": (
        "action.unit_m",
        [1000.0, 0.001, 0.0015],
        "action.unit_m=[1000, 0.001, 0.0015] not allowed; must be 3 per-step limits x, y, z in (0, 0.05] m",
    ),
    "unit 6 cm": (
        "action.unit_m",
        [0.06, 0.001, 0.0015],
        "action.unit_m=[0.06, 0.001, 0.0015] not allowed; must be 3 per-step limits x, y, z in (0, 0.05] m",
    ),
    "unit 45 deg": (
        "action.unit_deg",
        [45.0, 0.3],
        "action.unit_deg=[45, 0.3] not allowed; must be 2 per-step limits yaw, pitch in (0, 10] deg",
    ),
    "unit restated otherwise": (
        "per_step_limits.x_m",
        0.02,
        "per_step_limits.x_m=0.02 not allowed; must be 0.002 (the action unit it restates)",
    ),
    "lead 1 m": ("per_step_limits.max_lead_m", 1.0, "per_step_limits.max_lead_m=1 not allowed; allowed: 0 < value <= 0.05"),
    "retreat 10 m": (
        "release.retreat_m",
        10.0,
        "release.retreat_m=10 not allowed; with release.retreat_s=0.25 at 60 Hz the retreat moves 0.6667 m per control "
        "step; at most 0.05",
    ),
    "threshold NaN": ("action.release_threshold", math.nan, "action.release_threshold=nan not allowed; allowed: 0 < value < 1"),
    "threshold 1": ("action.release_threshold", 1.0, "action.release_threshold=1 not allowed; allowed: 0 < value < 1"),
    "stuck ratio 1.5": (
        "action.stuck_release.progress_ratio",
        1.5,
        "action.stuck_release.progress_ratio=1.5 not allowed; allowed: 0 < value < 1",
    ),
    "gain 2": ("nominal.gain", 2.0, "nominal.gain=2 not allowed; must be a fraction in [0, 1]"),
    "unknown mode": ("controller_mode", "hybrid", "controller_mode='hybrid' not allowed; allowed: nominal, residual, ppo_only"),
    "unknown fusion rule": (
        "action.fusion",
        "max(nominal, policy)",
        "action.fusion='max(nominal, policy)' not allowed; with controller_mode='residual' and forward_gate=false it must be "
        "'clip(nominal + policy, -1, 1)'",
    ),
    "swapped mode": (
        "controller_mode",
        "ppo_only",
        "action.fusion='clip(nominal + policy, -1, 1)' not allowed; with controller_mode='ppo_only' and forward_gate=false "
        "it must be 'clip(policy, -1, 1)'",
    ),
    "gate without its rule": (
        "action.forward_gate",
        True,
        "action.fusion='clip(nominal + policy, -1, 1)' not allowed; with controller_mode='residual' and forward_gate=true "
        f'it must be "{GATED}"',
    ),
    "flag not a boolean": ("action.release_at_rest", "yes", "action.release_at_rest='yes' not allowed; must be true or false"),
    "scale 0": (
        "observation.scales",
        [1.0] * 11 + [0.0],
        "observation.scales=[1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0] not allowed; must be a list of 12 finite numbers > 0",
    ),
    "observation of 13": ("observation.dim", 13, "observation.dim=13 not allowed; must be 12 (bookrl.task.observation.OBS_DIM)"),
    "book size negative": (
        "book_size_m",
        [0.156, -0.034, 0.236],
        "book_size_m=[0.156, -0.034, 0.236] not allowed; must be a list of 3 finite numbers > 0: depth, thickness, height (m)",
    ),
    "unknown gain": (
        "nominal.gains",
        0.5,
        "nominal.gains=0.5 not allowed; unknown key; allowed: gain, gate_lateral_m, gate_vertical_m, gate_yaw_deg, "
        "gate_pitch_deg, forward_max, forward_min, release_depth_m, push_forward, hover_m",
    ),
    "no control rate": ("rates.control_hz", None, f"has no rates.control_hz; {REQUIRED}"),
    "no gain": ("nominal.gain", None, f"has no nominal.gain; {REQUIRED}"),
    "no action": ("action", None, f"has no action; {REQUIRED}"),
    "no per-step limits": ("per_step_limits", None, f"has no per_step_limits; {REQUIRED}"),
}


def changed_meta(tmp_path, key, value) -> Path:
    meta = json.loads((SHIPPED / "policy_meta.json").read_text())
    *path, last = key.split(".")
    node = meta
    for part in path:
        node = node[part]
    if value is None:
        del node[last]
    else:
        node[last] = value
    out = tmp_path / "policy_meta.json"
    out.write_text(json.dumps(meta, indent=1))  # NaN and Infinity as Python's json writes and reads them
    return out


@pytest.mark.parametrize("case", list(META_CASES))
def test_a_bad_policy_meta_is_refused_on_load_in_one_line(tmp_path, case):
    key, value, want = META_CASES[case]
    meta = changed_meta(tmp_path, key, value)
    assert refused(lambda: ResidualRuntime.load(SHIPPED / "policy.pt", meta)) == "policy meta " + want
    assert refused(lambda: ResidualRuntime.nominal_only(meta)) == "policy meta " + want


@pytest.mark.parametrize("rate, shown", [(0, "0"), (-20.0, "-20"), (math.nan, "nan"), ("60", "'60'")])
def test_a_bad_runtime_rate_is_refused(rate, shown):
    assert refused(lambda: ResidualRuntime.nominal_only(SHIPPED / "policy_meta.json", control_hz=rate)) == (
        f"ResidualRuntime control_hz={shown} not allowed; must be a finite rate > 0 (Hz), or None for the meta's"
    )
    assert ResidualRuntime.nominal_only(SHIPPED / "policy_meta.json", control_hz=20).control_hz == 20


def test_a_policy_of_another_action_size_is_refused_on_load(tmp_path):
    import torch

    from bookrl.manifest import sha256

    torch.jit.script(torch.nn.Linear(12, 7)).save(str(tmp_path / "policy.pt"))
    # beside the shipped meta, it is not the policy that meta was exported with
    got = refused(lambda: ResidualRuntime.load(tmp_path / "policy.pt", SHIPPED / "policy_meta.json"))
    assert got.startswith(f"policy '{tmp_path / 'policy.pt'}' has sha256 ") and got.endswith(
        "not the policy this meta was exported with"
    )
    # with a meta that records it, the probe refuses its action size
    meta = json.loads((SHIPPED / "policy_meta.json").read_text())
    meta["policy_sha256"] = sha256(tmp_path / "policy.pt")
    (tmp_path / "policy_meta.json").write_text(json.dumps(meta))
    got = refused(lambda: ResidualRuntime.load(tmp_path / "policy.pt", tmp_path / "policy_meta.json"))
    assert got.startswith(f"policy '{tmp_path / 'policy.pt'}' maps a (1, 12) observation to [[")
    assert got.endswith("]] of shape (1, 7); must be (1, 6) finite actions")


def test_a_meta_without_the_policy_hash_is_refused_with_the_command_that_seals_it(tmp_path):
    import shutil

    shutil.copy(SHIPPED / "policy.pt", tmp_path / "policy.pt")
    meta = json.loads((SHIPPED / "policy_meta.json").read_text())
    del meta["policy_sha256"]
    (tmp_path / "policy_meta.json").write_text(json.dumps(meta))
    got = refused(lambda: ResidualRuntime.load(tmp_path / "policy.pt", tmp_path / "policy_meta.json"))
    assert "records no policy_sha256" in got and f"python tools/seal_checkpoint.py {tmp_path}" in got


@pytest.mark.parametrize("meta", sorted(POLICIES.glob("*/policy_meta.json")), ids=lambda p: p.parent.name)
def test_every_shipped_policy_meta_loads(meta):
    rt = ResidualRuntime.load(meta.parent / "policy.pt", meta)
    assert rt.mode == json.loads(meta.read_text())["controller_mode"]
    assert ResidualRuntime.nominal_only(meta).mode == "nominal"
