"""The controller of one control step, for N robots at once: nominal + fusion + release + increment.

The simulation (bookrl.insertion), the deployment runtime (bookrl.runtime) and the exported policy
metadata (bookrl.export) all use this module, so the three cannot drift apart:

    perceived task state --nominal_action--> nominal (N, 6)   [action units: one unit = one per-step limit]
    nominal, policy --fuse--> action (N, 6)                    [column 5: release signal a_g]
    a_g > release threshold while grasped --> phase 0 -> 0.5   [irreversible; release_floor: not short of the
                                                                 nominal's release depth; release_ceiling: at
                                                                 the latest before the fingers reach the mouth]
    phase 0.5 --ReleaseScript--> scripted open / retreat / reclose; the policy has no say
    action[:, :5] x unit --> task-space increment (dx, dy, dz in m; dyaw, dpitch in rad, slot frame)

`ControllerSpec` is what the controller needs from the configuration (or from a policy's meta);
`Controller` holds the per-robot phase and release timer.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from bookrl.control.fusion import (
    ACTION_DIM,
    ACTION_NAMES,
    FORWARD_GATE_RULE,
    FUSION_RULES,
    MODES,
    MOTION_DIM,
    RELEASE_COLUMN,
    RELEASE_THRESHOLD,
    fuse,
    gate_forward,
)
from bookrl.control.nominal import NominalGains, aligned, nominal_action
from bookrl.control.release import ReleaseScript
from bookrl.control.stuck import StuckDetector, StuckRelease
from bookrl.errors import require
from bookrl.task.phase import PHASE_GRASPED, PHASE_RELEASE
from bookrl.task.slot_frame import TaskState


@dataclass(frozen=True)
class ControllerSpec:
    mode: str  # nominal | residual | ppo_only
    unit_m: tuple  # per-step limits of x, y, z (m) = one action unit
    unit_deg: tuple  # per-step limits of yaw, pitch (deg)
    gains: NominalGains
    release_s: dict  # scripted release: open_s, retreat_s, close_s (s), retreat_m (m)
    control_hz: float
    release_threshold: float = RELEASE_THRESHOLD
    forward_gate: bool = False  # env.control.forward_gate: gate_forward (bookrl.control.fusion); False = the paper
    release_floor: bool = False  # env.control.release_floor: no release signal short of gains.release_depth_m
    stuck_release: StuckRelease | None = None  # env.control.stuck_release (bookrl.control.stuck); None = the paper
    # env.control.release_ceiling: a grasped book is released once the perceived TCP is this deep (m, slot frame; the
    # fingertips then `margin_m` short of the mouth, which fingers wider than the gap cannot enter); None = the paper
    release_ceiling_m: float | None = None
    # env.control.release_at_rest: the commanded TCP target is set to the measured pose on the release step (the
    # push's lead is dropped), so the arm does not lunge when the book stops resisting; False = the paper
    release_at_rest: bool = False

    def __post_init__(self):
        require(self.mode in MODES, f"controller mode '{self.mode}' unknown; allowed: {', '.join(MODES)}")

    @cached_property
    def unit(self) -> np.ndarray:
        """(5,) one action unit per motion column: x, y, z (m), yaw, pitch (rad)."""
        return np.array(list(self.unit_m) + list(np.radians(list(self.unit_deg))))

    @cached_property
    def release(self) -> ReleaseScript:
        """The release script in control steps at this controller's rate."""
        return ReleaseScript.from_cfg(self.release_s, self.control_hz)

    @classmethod
    def from_cfg(cls, env_cfg, nominal_cfg, mode: str, fingertip_ahead_m: float | None = None) -> "ControllerSpec":
        """From the resolved config: env (control, grasp.hover_m, control_hz), the nominal gains and the robot's
        fingertip_ahead_m (needed by the release ceiling)."""
        c = env_cfg["control"]
        ceiling = c.get("release_ceiling") or {}
        ceiling_m = None
        if ceiling.get("enabled", False):
            require(fingertip_ahead_m is not None, "env.control.release_ceiling needs the robot's fingertip_ahead_m")
            ceiling_m = -(float(fingertip_ahead_m) + float(ceiling["margin_m"]))
        gains = NominalGains.from_cfg(nominal_cfg, hover_m=float(env_cfg["grasp"]["hover_m"]))
        return cls(
            str(mode),
            tuple(float(v) for v in c["unit_m"]),
            tuple(float(v) for v in c["unit_deg"]),
            gains,
            _release_s(c["release"]),
            float(env_cfg["control_hz"]),
            forward_gate=bool(c.get("forward_gate", False)),
            release_floor=bool(c.get("release_floor", False)),
            stuck_release=StuckRelease.from_cfg(c.get("stuck_release")),
            release_ceiling_m=ceiling_m,
            release_at_rest=bool(c.get("release_at_rest", False)),
        )

    @classmethod
    def from_meta(cls, meta: dict, mode: str | None = None, control_hz: float | None = None) -> "ControllerSpec":
        """From a policy_meta.json dict (written with `to_meta`); control_hz recomputes the release step counts."""
        hz = float(control_hz if control_hz is not None else meta["rates"]["control_hz"])
        a = meta["action"]
        return cls(
            str(mode or meta["controller_mode"]),
            tuple(a["unit_m"]),
            tuple(a["unit_deg"]),
            NominalGains.from_cfg(meta["nominal"]),
            _release_s(meta["release"]),
            hz,
            float(a.get("release_threshold", RELEASE_THRESHOLD)),
            bool(a.get("forward_gate", False)),  # metas written before the gate existed: the paper's fusion
            bool(a.get("release_floor", False)),  # before the release floor: a_g releases at any depth
            StuckRelease.from_cfg(a.get("stuck_release")),  # and before the stuck release: none
            a.get("release_ceiling_m"),  # and before the ceiling and the release at rest: neither
            bool(a.get("release_at_rest", False)),
        )

    def to_meta(self) -> dict:
        """The controller's part of policy_meta.json (what `from_meta` reads back)."""
        r, u = self.release, [float(v) for v in self.unit]
        return {
            "controller_mode": self.mode,
            "action": {
                "dim": ACTION_DIM,
                "names": list(ACTION_NAMES),
                "range": [-1.0, 1.0],
                # one unit of action = one per-step limit of the fused command (x, y, z in m; yaw, pitch in rad)
                "unit": u,
                "unit_m": list(self.unit_m),
                "unit_deg": list(self.unit_deg),
                "release_threshold": float(self.release_threshold),
                "fusion": FUSION_RULES[self.mode] + (f"; {FORWARD_GATE_RULE}" if self.forward_gate else ""),
                "forward_gate": bool(self.forward_gate),
                # the release signal acts only from the nominal's release depth on (perceived leading face)
                "release_floor": bool(self.release_floor),
                "stuck_release": self.stuck_release.as_dict() if self.stuck_release else {"enabled": False},
                # perceived TCP depth (m, slot frame) at which a grasped book is released at the latest; None: no ceiling
                "release_ceiling_m": self.release_ceiling_m,
                # on the release step the commanded TCP target is the measured pose (the node resets its target)
                "release_at_rest": bool(self.release_at_rest),
            },
            "release": {
                **self.release_s,
                "open_steps": r.open_steps,
                "retreat_steps": r.retreat_steps,
                "close_steps": r.close_steps,
            },
            "nominal": self.gains.as_dict(),
            "per_step_limits": {"x_m": u[0], "y_m": u[1], "z_m": u[2], "yaw_rad": u[3], "pitch_rad": u[4]},
        }


def _release_s(rel) -> dict:
    return {k: float(rel[k]) for k in ("open_s", "retreat_s", "close_s", "retreat_m")}


# which rule made a release, as an episode's `released_stuck` metric records it (0: the release signal)
RELEASED_BY_STUCK_RULE, RELEASED_BY_CEILING = 1.0, 2.0


class Command(NamedTuple):
    delta: np.ndarray  # (N, 5) task-space increment in the slot frame: dx, dy, dz (m), dyaw, dpitch (rad)
    released: np.ndarray  # (N,) bool: release requested on this step (phase 0 -> 0.5)
    in_release: np.ndarray  # (N,) bool: the scripted release is running (the policy has no say)
    grip: np.ndarray  # (N,) gripper code (bookrl.control.release: GRIP_HOLD / GRIP_OPEN / GRIP_CLOSE)
    action: np.ndarray  # (N, 6) fused action in action units (a_g in column 5)
    stuck_release: np.ndarray  # (N,) bool: released on this step by the stuck rule, not by the release signal
    ceiling_release: np.ndarray  # (N,) bool: released on this step by the release ceiling (and by nothing else)


class Controller:
    """Phase and release timer of N robots, and the step that turns state + policy into a command."""

    def __init__(self, spec: ControllerSpec, n: int):
        self.spec, self.n = spec, int(n)
        self.phase = np.zeros(self.n)
        self.timer = np.zeros(self.n, int)
        rule = spec.stuck_release
        self.stuck = StuckDetector(rule, rule.window_steps(spec.control_hz), self.n) if rule else None

    def reset(self, idx) -> None:
        self.phase[idx] = PHASE_GRASPED
        self.timer[idx] = 0
        if self.stuck is not None:
            self.stuck.reset(idx)

    def nominal(self, s: TaskState, seat_depth: np.ndarray, aligned_now=None) -> np.ndarray:
        """(N, 6) nominal action in the perceived slot frame (aligned_now: `aligned(s, gains)`, if known)."""
        return nominal_action(s, self.phase, seat_depth, self.spec.unit, self.spec.gains, aligned_now)

    def command(self, s: TaskState, seat_depth: np.ndarray, policy_action: np.ndarray) -> Command:
        """One step's command from the perceived task state and the policy's action in [-1, 1]
        (ignored by the nominal mode). Starts the release where it is requested; call `advance` after
        the step has been carried out."""
        spec = self.spec
        aligned_now = aligned(s, spec.gains)  # the nominal's gates; the forward gate reuses them
        nominal = self.nominal(s, seat_depth, aligned_now)
        act = fuse(spec.mode, nominal, policy_action)
        if spec.forward_gate:
            closed = (self.phase == PHASE_GRASPED) & (s.lead_depth < 0.0) & ~aligned_now
            act = gate_forward(act, nominal, closed)
        delta = act[:, :MOTION_DIM] * spec.unit
        grasped = self.phase == PHASE_GRASPED
        released = grasped & (act[:, RELEASE_COLUMN] > spec.release_threshold)
        if spec.release_floor:  # the policy may delay the nominal's release, not bring it forward
            released &= s.lead_depth >= spec.gains.release_depth_m
        by_rule = np.zeros(self.n, bool)
        if self.stuck is not None:  # a book pushed without advancing, deep enough: released too
            by_rule = self.stuck.stuck(s.lead_depth, grasped) & ~released
            released |= by_rule
            self.stuck.record(s.lead_depth, delta[:, 0])
        by_ceiling = np.zeros(self.n, bool)
        if spec.release_ceiling_m is not None:  # the fingers would reach the mouth: released now
            by_ceiling = grasped & (s.tcp_pos[:, 0] >= spec.release_ceiling_m) & ~released
            released |= by_ceiling
        self.phase[released] = PHASE_RELEASE
        self.timer[released] = 0
        in_rel, dx, grip = spec.release.command(self.phase, self.timer)
        delta[in_rel] = 0.0
        delta[:, 0] += dx
        return Command(delta, released, in_rel, grip, act, by_rule, by_ceiling)

    def advance(self, in_release: np.ndarray) -> None:
        """After the step: count release steps; the script's end starts post-release seating."""
        self.spec.release.advance(self.phase, self.timer, in_release)
