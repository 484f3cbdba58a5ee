"""Deployment runtime: the controller of the simulation, without the simulation.

Imports neither PyBullet nor Hydra / OmegaConf. It is built from the two files `bookrl.export`
writes (`policy.pt`, `policy_meta.json`), or from `policy_meta.json` alone for the nominal
controller, and turns the geometric state a real robot has into the same command the simulated
task computes: it calls the project's own numpy modules (task state: bookrl.task.slot_frame,
observation: bookrl.task.observation, nominal: bookrl.control.nominal, fusion:
bookrl.control.fusion) and runs the scripted open-retreat-reclose release (phase 0 -> 0.5 -> 1).

State in, per control step (all in the robot's *perceived* slot frame: x from the shelf mouth to
the back, y along the row, z up; origin on the base-board top at the gap's centre line):
book pose (position + rotation matrix or xyzw quaternion), tool (TCP) pose, gripper opening
(sum of both finger positions / (2 * finger stroke), 0 closed .. 1 open), book size (depth,
thickness, height in m). A policy trained with env.observation.book_pose=from_tcp (its meta's
observation.book_pose) takes no book pose: the runtime is reset with the calibrated grasp transform
(`reset(book_in_tcp=T)`, the book's 4x4 pose in the TCP frame) and reconstructs the book from the
TCP while grasped, frozen in place after release, exactly as the simulation does (bookrl.task.book_pose).
Command out: task-space increment (dx, dy, dz, dyaw, dpitch) in metres / radians in the slot frame
(translate along the slot axes, rotate about slot z then slot y, about the TCP: `apply_delta` below
does it), whether release was requested on this step, the phase, and the gripper command ("hold" =
keep squeezing, "open", "close" = close fully).

What a ROS 2 node calls (pseudo-code; no rclpy here):

    from bookrl.runtime import ResidualRuntime, RobotState, apply_delta
    rt = ResidualRuntime.load("policy.pt", "policy_meta.json")     # or ResidualRuntime.nominal_only("policy_meta.json")
    T_slot = perception.slot_pose_in_base()                          # once, at hand-off (4x4)
    target = tf.lookup("base", "tcp")                                # commanded TCP pose, starts at the measured one
    rt.reset(book_in_tcp=T_book_in_tcp)                              # from_tcp policies: the grasp calibration
    every 1 / rt.control_hz seconds:
        T_tcp = tf.lookup("base", "tcp")
        T_book = None if rt.book_pose == "from_tcp" else tracker.book_in_base()  # from_tcp: reconstructed
        state = RobotState.from_world(T_book, T_tcp, T_slot, gripper.opening() / gripper.max_opening(), BOOK_SIZE)
        cmd = rt.step(state)
        if cmd.release_request and rt.spec.release_at_rest:          # meta action.release_at_rest: the release
            target = T_tcp                                           # starts from the measured pose
        target = apply_delta(target, cmd.delta, T_slot)              # accumulate in the slot frame
        servo.publish(clamp_lead(target, T_tcp))                     # same anti wind-up as the sim (meta per_step_limits)
        gripper.send({"hold": SQUEEZE, "open": OPEN, "close": CLOSE}[cmd.gripper])
        if rt.phase == 1.0 and seated(state): break                  # success check is the node's

The controller step itself (nominal, fusion, release request, scripted release, increment) is
bookrl.control.pipeline's, the code the simulation runs; the gripper-opening normalisation is
InsertionTask.opening's (sum of fingers / twice the stroke).

What a robot would not survive is refused (bookrl.runtime_checks): policy_meta.json on load (required keys, rates,
action units, thresholds, modes, the fusion rule), the grasp transform on reset, every RobotState on every step
(shapes, finite values, proper rotations, unit quaternions, the opening in [0, 1], a positive book size). A refusal
is one BookRLError line naming the field, its value and what is allowed; `step` then returns no command and its
state (phase, release timer, stuck-release window, reconstructed book, step count) stays as it was, so the node
stops the robot, or steps again with a good state as though the bad one had never come.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from bookrl.control.fusion import ACTION_DIM, MODES, MOTION_DIM
from bookrl.control.pipeline import Controller, ControllerSpec
from bookrl.control.release import GRIPPER_COMMANDS
from bookrl.errors import BookRLError, require
from bookrl.manifest import sha256, verify_shipped
from bookrl.runtime_checks import NO_BOOK, array, check_book_size, check_meta, check_opening, check_pose, check_state, show
from bookrl.task.book_pose import PerceivedBook, book_in_tcp, book_pose_mode
from bookrl.task.observation import OBS_DIM, observation
from bookrl.task.phase import PHASE_GRASPED
from bookrl.task.slot_frame import TaskState, rot_to_quat, seated_lead_depth, task_state


def _rot(r) -> np.ndarray:
    r = np.asarray(r, dtype=np.float64)
    if r.shape == (4,):  # xyzw quaternion
        from bookrl.task.slot_frame import quat_to_rot

        return quat_to_rot(r[None])[0]
    require(r.shape == (3, 3), f"rotation must be a 3x3 matrix or an xyzw quaternion; got shape {r.shape}")
    return r


@dataclass
class RobotState:
    """Geometric state in the perceived slot frame (one robot). The book pose is None when the runtime
    reconstructs it from the TCP (book_pose from_tcp)."""

    book_pos: np.ndarray | None  # (3,) book centre
    book_rot: np.ndarray | None  # (3,3) book axes (depth, thickness, height) as columns, or (4,) xyzw quaternion
    tcp_pos: np.ndarray  # (3,)
    tcp_rot: np.ndarray  # (3,3) TCP axes as columns (z = approach), or (4,) quaternion
    opening: float  # gripper opening, normalised to [0, 1]
    book_size: np.ndarray  # (3,) depth, thickness, height (m)

    @classmethod
    def from_world(cls, T_book, T_tcp, T_slot, opening, book_size) -> "RobotState":
        """4x4 poses in one common frame (robot base or world) -> state in the slot frame T_slot (T_book may be None).
        Each input is checked first (bookrl.runtime_checks): one BookRLError line naming the bad one."""
        T_tcp, T_slot = (check_pose(f"RobotState.from_world {k}", T) for k, T in (("T_tcp", T_tcp), ("T_slot", T_slot)))
        Ft, o = T_slot[:3, :3].T, T_slot[:3, 3]
        T_book = None if T_book is None else check_pose("RobotState.from_world T_book", T_book)
        check_opening(opening)
        check_book_size(book_size)
        return cls(
            None if T_book is None else Ft @ (T_book[:3, 3] - o),
            None if T_book is None else Ft @ T_book[:3, :3],
            Ft @ (T_tcp[:3, 3] - o),
            Ft @ T_tcp[:3, :3],
            float(opening),
            np.asarray(book_size, dtype=np.float64),
        )


class Command(NamedTuple):
    delta: np.ndarray  # (5,) dx, dy, dz (m), dyaw, dpitch (rad) in the slot frame
    release_request: bool  # True on the step at which release was requested (phase 0 -> 0.5)
    phase: float  # phase this command belongs to (0, 0.5 or 1)
    gripper: str  # "hold" | "open" | "close"
    action: np.ndarray  # (6,) fused action in units of the per-step limits (a_g in column 5)
    stuck_release: bool  # the release requested on this step came from env.control.stuck_release (bookrl.control.stuck)


def task_state_of(state: RobotState, book: PerceivedBook | None = None, grasped: bool = True) -> TaskState:
    """TaskState (batch of 1) of a slot-frame state: bookrl.task.slot_frame.task_state with an identity frame.

    book: a from_tcp PerceivedBook holding the grasp transform; the book pose then comes from the TCP
    (while `grasped`) or stays where it was last reconstructed, and state.book_pos / book_rot are not read."""
    tcp_pos, tcp_rot = np.asarray(state.tcp_pos, dtype=np.float64)[None], _rot(state.tcp_rot)[None]
    if book is None or book.mode == "true":
        require(state.book_pos is not None and state.book_rot is not None, NO_BOOK)
        book_pos, book_quat = np.asarray(state.book_pos, dtype=np.float64)[None], rot_to_quat(_rot(state.book_rot)[None])
    else:
        book_pos, book_quat = book(None, None, tcp_pos, tcp_rot, np.array([grasped]))
    return task_state(
        book_pos, book_quat, tcp_pos, tcp_rot, np.zeros((1, 3)), np.asarray(state.book_size, dtype=np.float64)[None]
    )


def grasp_transform(T_book, T_tcp) -> np.ndarray:
    """The book's 4x4 pose in the TCP frame from both poses in one frame (the calibration at the hand-off);
    the rigid inverse (R^T), as the simulation records it (bookrl.task.book_pose.book_in_tcp)."""
    T_book, T_tcp = np.asarray(T_book, dtype=np.float64), np.asarray(T_tcp, dtype=np.float64)
    pos, rot = book_in_tcp(T_book[None, :3, 3], T_book[None, :3, :3], T_tcp[None, :3, 3], T_tcp[None, :3, :3])
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rot[0], pos[0]
    return out


META_FORMAT = "bookrl-policy-1"  # policy_meta.json's format tag (written by bookrl.export)


def load_meta(meta) -> dict:
    if isinstance(meta, dict):
        return meta
    path = Path(meta)
    require(path.is_file(), f"policy meta '{path}' not found")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise BookRLError(f"policy meta '{path}' is not valid JSON ({type(err).__name__})") from None
    require(
        isinstance(data, dict) and data.get("format") == META_FORMAT,
        f"policy meta '{path}' is not a bookrl policy meta (format {data.get('format') if isinstance(data, dict) else '?'})",
    )
    return data


def check_policy_file(policy_path, meta: dict) -> None:
    """policy.pt is the file its meta was exported with: its sha256 is the meta's policy_sha256 (bookrl.export
    records it; tools/seal_checkpoint.py adds it to older exports), wherever the pair lies and whatever its name."""
    recorded = meta.get("policy_sha256")
    require(
        isinstance(recorded, str),
        f"policy meta for '{policy_path}' records no policy_sha256; re-export the policy, or seal the export once: "
        f"python tools/seal_checkpoint.py {Path(policy_path).parent}",
    )
    got = sha256(policy_path)
    require(
        got == recorded,
        f"policy '{policy_path}' has sha256 {got[:12]}..., its meta records {recorded[:12]}...: "
        "not the policy this meta was exported with",
    )


class ResidualRuntime:
    """Nominal + (optional) exported residual policy + release script, for one robot."""

    def __init__(self, meta, policy=None, control_hz: float | None = None, nominal_only: bool = False):
        self.meta = m = load_meta(meta)
        check_meta(m, control_hz)  # one BookRLError line naming the key, before anything is built from it
        mode = "nominal" if nominal_only else str(m["controller_mode"])
        require(mode in MODES, f"controller mode '{mode}' unknown; allowed: {', '.join(MODES)}")
        require(
            (policy is None) == (mode == "nominal"),
            f"controller '{mode}' {'needs a policy (policy.pt)' if policy is None else 'takes no policy'}",
        )
        self.policy = policy
        self.spec = ControllerSpec.from_meta(m, mode=mode, control_hz=control_hz)
        self.control_hz = self.spec.control_hz  # the release script's step counts follow it
        self.seat_depth_m = float(m["seat_depth_m"])  # for the default book (book_size_m)
        self.default_book_depth_m = float(m["book_size_m"][0])
        # The book pose the policy was trained with (metas written before the key have none: the true pose).
        self.book_pose = book_pose_mode(m["observation"].get("book_pose", "true"), "policy meta observation.book_pose")
        self.reset()

    @property
    def mode(self) -> str:
        return self.spec.mode

    @classmethod
    def load(cls, policy_path, meta_path, control_hz: float | None = None) -> "ResidualRuntime":
        import torch

        require(Path(policy_path).is_file(), f"policy '{policy_path}' not found")
        verify_shipped(policy_path)  # shipped exports (policies/NAME/) are checked against policies/manifest.json
        if isinstance(meta_path, (str, Path)):
            verify_shipped(meta_path)
        check_policy_file(policy_path, load_meta(meta_path))
        try:
            policy = torch.jit.load(str(policy_path), map_location="cpu").eval()
        except Exception as err:  # not a TorchScript file
            raise BookRLError(f"policy '{policy_path}' is not a TorchScript file ({type(err).__name__})") from None
        rt = cls(meta_path, policy, control_hz)
        rt.probe_policy(policy_path)
        return rt

    def probe_policy(self, name) -> None:
        """The policy maps a (1, OBS_DIM) observation to ACTION_DIM finite actions (one line naming the file otherwise)."""
        try:
            a = self.policy_action(np.zeros((1, OBS_DIM)))
        except Exception as err:  # a TorchScript module of another shape, or one that fails on any input
            raise BookRLError(f"policy '{name}' fails on a (1, {OBS_DIM}) observation ({type(err).__name__})") from None
        require(
            a.shape == (1, ACTION_DIM) and np.isfinite(a).all(),
            f"policy '{name}' maps a (1, {OBS_DIM}) observation to {show(a)} of shape {a.shape}; "
            f"must be (1, {ACTION_DIM}) finite actions",
        )

    @classmethod
    def nominal_only(cls, meta, control_hz: float | None = None) -> "ResidualRuntime":
        return cls(meta, None, control_hz, nominal_only=True)

    def reset(self, book_in_tcp=None):
        """A new episode. book_in_tcp: the calibrated grasp transform (4x4 book pose in the TCP frame, see
        grasp_transform); book_pose from_tcp needs it before the first step, book_pose true ignores it. A bad one
        is refused (one BookRLError line) before anything is reset."""
        T = None if book_in_tcp is None else check_pose("reset book_in_tcp", book_in_tcp)
        self.ctrl = Controller(self.spec, 1)
        self.steps = 0
        self.book = PerceivedBook(self.book_pose, 1)
        self.has_grasp = T is not None
        if T is not None:
            self.book.set_grasp([0], T[:3, 3], T[:3, :3])

    @property
    def phase(self) -> float:
        return float(self.ctrl.phase[0])

    @phase.setter
    def phase(self, value: float):
        self.ctrl.phase[0] = value

    @property
    def phase_timer(self) -> int:
        return int(self.ctrl.timer[0])

    @phase_timer.setter
    def phase_timer(self, value: int):
        self.ctrl.timer[0] = value

    # ------------------------------------------------------------------ pieces
    def task_state(self, state: RobotState) -> TaskState:
        """The task state this runtime works in (task_state_of with its book pose: the state's, or from_tcp's)."""
        if self.book_pose == "from_tcp":
            require(self.has_grasp, "policy book_pose from_tcp: reset(book_in_tcp=T) with the grasp transform first")
        return task_state_of(state, self.book, grasped=self.phase == PHASE_GRASPED)

    def seat_depth(self, state: RobotState) -> np.ndarray:
        """(1,) target leading-face depth of this book (bookrl.task.slot_frame.seated_lead_depth)."""
        return np.array([seated_lead_depth(float(state.book_size[0]), self.seat_depth_m, self.default_book_depth_m)])

    def observe(self, s: TaskState, opening: float, seat_depth: np.ndarray) -> np.ndarray:
        """(1, 12) float64 observation (bookrl.task.observation), before the policy's own normalisation."""
        return observation(s, np.array([self.phase]), np.array([float(opening)]), seat_depth)

    def policy_action(self, obs: np.ndarray) -> np.ndarray:
        """(1, 6) policy action in [-1, 1] (float32 network, as the TorchRL env feeds it)."""
        if self.policy is None:
            return np.zeros((1, ACTION_DIM))
        import torch

        with torch.no_grad():
            a = self.policy(torch.as_tensor(obs, dtype=torch.float32).reshape(1, OBS_DIM))
        return np.clip(a.numpy().astype(np.float64), -1.0, 1.0)

    # ------------------------------------------------------------------ step
    def step(self, state: RobotState) -> Command:
        """One control step: the simulation's controller (bookrl.control.pipeline) on this state. A state that fails its
        checks (bookrl.runtime_checks.check_state) raises one BookRLError line before anything changes."""
        require(isinstance(state, RobotState), f"step takes a RobotState, not {type(state).__name__}")
        check_state(state, need_book=self.book_pose == "true")
        s = self.task_state(state)
        seat = self.seat_depth(state)
        policy = self.policy_action(self.observe(s, state.opening, seat)) if self.mode != "nominal" else np.zeros((1, ACTION_DIM))
        cmd = self.ctrl.command(s, seat, policy)
        # Unreachable with checked inputs (every column is clipped or scripted); kept so that no NaN ever leaves here.
        array("command delta", cmd.delta[0], ((MOTION_DIM,),), "must be finite (a bug: please report the state)")
        out = Command(
            cmd.delta[0].copy(),
            bool(cmd.released[0]),
            self.phase,
            GRIPPER_COMMANDS[int(cmd.grip[0])],
            cmd.action[0].copy(),
            bool(cmd.stuck_release[0]),
        )
        self.steps += 1
        self.ctrl.advance(cmd.in_release)
        return out


def apply_delta(target, delta, T_slot):
    """Accumulate a command into a 4x4 TCP target (same rule as the sim: bookrl.control.targets.apply_increment)."""
    from bookrl.control.targets import apply_increment  # pulls bookrl.kinematics (torch), not PyBullet

    target = np.asarray(target, dtype=np.float64)
    F = np.asarray(T_slot, dtype=np.float64)[:3, :3][None]
    d = np.asarray(delta, dtype=np.float64)
    pos, rot = apply_increment(target[None, :3, 3], target[None, :3, :3], d[None, :3], d[3:4], d[4:5], F)
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rot[0], pos[0]
    return out
