"""Nominal geometric controller (the paper's prior), in action units (one unit = one per-step limit).

Phase 0 (grasped): proportional correction of lateral position, height, yaw and pitch toward the slot;
forward motion only while aligned within the gates, with a forward step that shrinks with depth;
release requested once the leading face is deep enough while aligned.
Phase 1 (after release): push forward with the closed gripper toward the seated depth, keeping the
tool centred on the book and square to the slot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bookrl.config_fields import MISSING, fraction, nonneg, positive
from bookrl.control.fusion import ACTION_DIM, MOTION_DIM, RELEASE_COLUMN
from bookrl.task.phase import PHASE_GRASPED, PHASE_POST
from bookrl.task.slot_frame import TaskState, tool_yaw_pitch


@dataclass(frozen=True)
class NominalConfig:
    """The nominal group's node (conf/nominal/geometric.yaml; bookrl.config_schema), each gain with its range (units
    in the names; steps in action units)."""

    gain: float = fraction()  # fraction of the error corrected per step
    gate_lateral_m: float = positive()  # forward motion only when |lateral| below this ...
    gate_vertical_m: float = positive()
    gate_yaw_deg: float = positive()
    gate_pitch_deg: float = positive()
    forward_max: float = positive()  # forward step (units) outside the slot
    forward_min: float = nonneg()  # forward step at the release depth
    release_depth_m: float = positive()  # leading face depth at which the nominal requests release
    push_forward: float = nonneg()  # post-release push step (units)


@dataclass(frozen=True)
class NominalGains(NominalConfig):
    """The nominal's gains (NominalConfig), and the hover height it holds."""

    hover_m: float = nonneg()  # book bottom above the board while grasped (env.grasp.hover_m)

    def __post_init__(self):
        unset = [k for k in self.__dataclass_fields__ if getattr(self, k) is MISSING]
        if unset:  # every gain is needed (the defaults only mark the config node's keys as set by the YAML)
            raise TypeError(f"NominalGains without {', '.join(unset)}")

    @classmethod
    def from_cfg(cls, cfg, hover_m: float | None = None) -> "NominalGains":
        """cfg: the nominal gains (conf/nominal, or a policy meta's "nominal", which includes hover_m)."""
        values = {k: float(v) for k, v in dict(cfg).items()}
        if hover_m is not None:
            values["hover_m"] = float(hover_m)
        return cls(**values)

    def as_dict(self) -> dict:
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}


def gates(s: TaskState, g: NominalGains) -> dict[str, np.ndarray]:
    """(N,) bool per alignment gate: lateral, height above the hover, yaw, pitch each within its bound."""
    return {
        "lateral": np.abs(s.lateral) < g.gate_lateral_m,
        "vertical": np.abs(s.vertical - g.hover_m) < g.gate_vertical_m,
        "yaw": np.abs(s.yaw) < np.radians(g.gate_yaw_deg),
        "pitch": np.abs(s.pitch) < np.radians(g.gate_pitch_deg),
    }


def aligned(s: TaskState, g: NominalGains) -> np.ndarray:
    """(N,) bool: the book is within every alignment gate (`gates`)."""
    open_ = gates(s, g)
    return open_["lateral"] & open_["vertical"] & open_["yaw"] & open_["pitch"]


def nominal_action(s: TaskState, phase: np.ndarray, seat_depth: np.ndarray, unit: np.ndarray, g: NominalGains, aligned_now=None):
    """Return (N,6) action in units: [x, y, z, yaw, pitch, a_g]; a_g = 1 requests release.
    aligned_now: `aligned(s, g)` where the caller has it already."""
    n = phase.shape[0]
    a = np.zeros((n, ACTION_DIM))
    e_y, e_z = s.lateral, s.vertical - g.hover_m
    if aligned_now is None:
        aligned_now = aligned(s, g)
    frac = np.clip(s.lead_depth / g.release_depth_m, 0.0, 1.0)
    forward = np.where(aligned_now, g.forward_max + (g.forward_min - g.forward_max) * frac, 0.0)
    grasped = phase == PHASE_GRASPED
    a[:, 0] = np.where(grasped, forward, 0.0)
    a[:, 1] = -g.gain * e_y / unit[1]
    a[:, 2] = -g.gain * e_z / unit[2]
    a[:, 3] = -g.gain * s.yaw / unit[3]
    a[:, 4] = -g.gain * s.pitch / unit[4]
    a[:, RELEASE_COLUMN] = (grasped & aligned_now & (s.lead_depth >= g.release_depth_m)).astype(np.float64)
    # Post-release push: tool centred on the book (y, z), approach axis square to the slot.
    post = phase >= PHASE_POST
    tool_yaw, tool_pitch = tool_yaw_pitch(s.tcp_rot)
    d = s.book_pos - s.tcp_pos
    remaining = seat_depth - s.lead_depth
    push = np.clip(remaining / unit[0], 0.0, g.push_forward)
    a[post, 0] = push[post]
    a[post, 1] = (g.gain * d[:, 1] / unit[1])[post]
    a[post, 2] = (g.gain * d[:, 2] / unit[2])[post]
    a[post, 3] = (-g.gain * tool_yaw / unit[3])[post]
    a[post, 4] = (-g.gain * tool_pitch / unit[4])[post]
    a[:, :MOTION_DIM] = np.clip(a[:, :MOTION_DIM], -1.0, 1.0)
    return a
