"""What the deployment runtime (bookrl.runtime) refuses: a robot state it cannot trust, a policy_meta.json it cannot run.

Per control step (`check_state`, `check_pose`, `check_opening`, `check_book_size`): every array of the right shape,
finite, rotations proper (orthonormal within ROT_TOL, det +1), quaternions unit length (within QUAT_TOL), the gripper
opening within OPENING_RANGE, the book size positive. On load (`check_meta`): the keys the runtime and the
node read are present, rates, action units, thresholds and modes within the same rules as the config
(bookrl.config_schema), the fusion rule the one bookrl.control.fusion gives for the meta's controller mode.

Each refusal is one BookRLError line naming the field, its value (short) and what is allowed; the caller stops the
robot. Nothing here converts or rounds a value: what passes reaches the controller bit for bit as it was given.
The allowed values are those of the modules that own them (modes and fusion rules: bookrl.control.fusion; gains:
bookrl.control.nominal; the release script: bookrl.control.release; the observation: bookrl.task.observation).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from bookrl.control.fusion import (
    ACTION_DIM,
    FORWARD_GATE_RULE,
    FUSION_RULES,
    MAX_UNIT_DEG,
    MAX_UNIT_M,
    MODES,
    RELEASE_THRESHOLD,
)
from bookrl.control.nominal import NominalGains
from bookrl.control.release import ReleaseScript
from bookrl.control.stuck import StuckRelease
from bookrl.errors import BookRLError, require
from bookrl.task.observation import OBS_DIM

ROT_TOL = 1e-5  # max |R^T R - I| entry of a rotation matrix (and of a 4x4 pose's bottom row from [0, 0, 0, 1])
QUAT_TOL = 1e-3  # | |q| - 1 | of an xyzw quaternion (scipy normalises it; a zero or far-off one is a broken input)
# the gripper opening's accepted range: 0 closed .. 1 open, with room for what the simulated xArm7 reads while its
# gear-coupled fingers spring open and squeeze past closed (2.06 and -0.22 measured); a reading outside is a fault
OPENING_RANGE = (-0.5, 2.5)
NO_BOOK = "RobotState has no book pose; book_pose true needs one"
POSITION = "must be 3 finite numbers, shape (3,): x, y, z (m)"
ROTATION = "must be finite, a rotation matrix of shape (3, 3) (axes as columns) or an xyzw quaternion of shape (4,)"
POSE = "must be a 4x4 pose: finite, rotation part proper (orthonormal, det +1), bottom row [0, 0, 0, 1]"


# ------------------------------------------------------------------ showing a value in one short line


def show(value) -> str:
    """A value as the config's messages write it (true / null / 'text' / 60 / 0.002), arrays to 4 digits."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, str):
        text = repr(value)
        return text if len(text) <= 60 else text[:57] + "..."
    if isinstance(value, np.ndarray):
        return _show_array(value)
    if isinstance(value, (int, float, np.integer, np.floating)):
        return f"{float(value):.6g}"
    if isinstance(value, (list, tuple)):
        try:
            return _show_array(np.asarray(value, dtype=np.float64))
        except (TypeError, ValueError):
            pass
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _show_array(a: np.ndarray) -> str:
    if a.size > (16 if a.ndim == 1 else 9):  # a 4x4 pose: its shape, and where it is not finite
        bad = np.argwhere(~np.isfinite(a)) if a.dtype.kind == "f" else []
        where = f", {len(bad)} entries not finite, the first at {tuple(int(i) for i in bad[0])}" if len(bad) else ""
        return f"<array of shape {a.shape}{where}>"
    if a.ndim == 0:
        return f"{float(a):.4g}"
    return "[" + ", ".join(_show_array(row) for row in a) + "]"


def fail(key: str, value, allowed: str):
    raise BookRLError(f"{key}={show(value)} not allowed; {allowed}")


# ------------------------------------------------------------------ per-step inputs


def array(key: str, value, shapes: tuple, what: str) -> np.ndarray:
    """`value` as a finite float64 array of one of `shapes` (a checked copy; the caller's value is not changed)."""
    try:
        raw = np.asarray(value)
        ok = raw.dtype.kind in "biuf"
    except (TypeError, ValueError):  # ragged nesting
        ok = False
    if not ok:
        fail(key, value, what)
    if raw.shape not in shapes:
        raise BookRLError(f"{key} of shape {raw.shape} not allowed; {what}")
    a = raw.astype(np.float64)
    if not np.isfinite(a).all():
        fail(key, a, what)
    return a


def check_rotation(key: str, value) -> None:
    """A 3x3 rotation matrix (orthonormal within ROT_TOL, det +1) or an xyzw quaternion of unit length."""
    r = array(key, value, ((3, 3), (4,)), ROTATION)
    if r.shape == (4,):
        norm = float(np.linalg.norm(r))
        if abs(norm - 1.0) > QUAT_TOL:
            fail(key, r, f"must be a unit xyzw quaternion (|q| = 1 within {QUAT_TOL:g}); |q| = {norm:.4g}")
        return
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    det = float(np.linalg.det(r))
    if err > ROT_TOL or det <= 0.0:
        fail(
            key,
            r,
            f"must be a proper rotation (R^T R = I within {ROT_TOL:g}, det +1); max |R^T R - I| = {err:.3g}, det {det:.4g}",
        )


def check_pose(key: str, value) -> np.ndarray:
    """A 4x4 rigid pose: finite, its rotation part proper, its bottom row [0, 0, 0, 1] (a transposed pose has the
    translation there)."""
    T = array(key, value, ((4, 4),), POSE)
    if np.abs(T[3] - (0.0, 0.0, 0.0, 1.0)).max() > ROT_TOL:
        fail(f"{key} bottom row", T[3], POSE + " (a transposed pose has the translation there)")
    check_rotation(f"{key} rotation", T[:3, :3])
    return T


def check_opening(value) -> None:
    lo, hi = OPENING_RANGE
    what = f"must be one finite number in [{lo:g}, {hi:g}] (the gripper opening: 0 closed .. 1 open)"
    o = array("RobotState.opening", value, ((),), what)
    if not lo <= float(o) <= hi:
        fail("RobotState.opening", o, what)


def check_book_size(value) -> None:
    what = "must be 3 finite numbers > 0, shape (3,): depth, thickness, height (m)"
    s = array("RobotState.book_size", value, ((3,),), what)
    if not (s > 0.0).all():
        fail("RobotState.book_size", s, what)


def check_state(state, need_book: bool) -> None:
    """Every field of a RobotState (bookrl.runtime); `need_book`: the runtime reads the state's book pose (book_pose
    true). A book pose given to a from_tcp runtime is not read, but still checked: garbage there means a broken node."""
    if need_book:
        require(state.book_pos is not None and state.book_rot is not None, NO_BOOK)
    if state.book_pos is not None:
        array("RobotState.book_pos", state.book_pos, ((3,),), POSITION)
    if state.book_rot is not None:
        check_rotation("RobotState.book_rot", state.book_rot)
    array("RobotState.tcp_pos", state.tcp_pos, ((3,),), POSITION)
    check_rotation("RobotState.tcp_rot", state.tcp_rot)
    check_opening(state.opening)
    check_book_size(state.book_size)


# ------------------------------------------------------------------ policy_meta.json


class _Meta:
    """Range checks on a policy meta dict; keys are dotted paths, messages 'policy meta KEY=VALUE not allowed; ...'."""

    PREFIX = "policy meta "
    REQUIRED = object()

    def __init__(self, meta: dict):
        self.meta = meta

    def get(self, key: str, default=REQUIRED):
        node, parts = self.meta, key.split(".")
        for i, part in enumerate(parts):
            if not isinstance(node, dict):
                fail(self.PREFIX + ".".join(parts[:i]), node, "must be a JSON object")
            if part not in node:
                if default is not self.REQUIRED and i == len(parts) - 1:
                    return default
                raise BookRLError(f"{self.PREFIX}has no {'.'.join(parts[: i + 1])}; it is required (bookrl.export writes it)")
            node = node[part]
        return node

    def fail(self, key: str, allowed: str, value=REQUIRED):
        fail(self.PREFIX + key, self.get(key) if value is self.REQUIRED else value, allowed)

    def number(self, key, lo=None, hi=None, lo_open=False, hi_open=False, what=None, default=REQUIRED):
        v = self.get(key, default)
        ok = _finite(v) and (lo is None or (v > lo if lo_open else v >= lo)) and (hi is None or (v < hi if hi_open else v <= hi))
        if not ok:
            self.fail(key, what or _range_text(lo, hi, lo_open, hi_open), v)
        return v

    def vector(self, key, length, lo=0.0, hi=None, what=None) -> list:
        """`length` finite numbers, each > lo (and <= hi)."""
        v = self.get(key)
        ok = isinstance(v, list) and len(v) == length and all(_finite(x) and x > lo and (hi is None or x <= hi) for x in v)
        if not ok:
            bound = f" in ({lo:g}, {hi:g}]" if hi is not None else f" > {lo:g}"
            self.fail(key, what or f"must be a list of {length} finite numbers{bound}")
        return v

    def flag(self, key) -> bool:
        v = self.get(key, False)
        if not isinstance(v, bool):
            self.fail(key, "must be true or false")
        return v

    def same(self, key, want: list) -> None:
        """`key` holds `want` (the same quantity written twice, for the node), to a relative 1e-9."""
        v = self.get(key)
        got = v if isinstance(v, list) else [v]
        ok = len(got) == len(want) and all(_finite(g) and math.isclose(g, w, rel_tol=1e-9) for g, w in zip(got, want))
        if not ok:
            self.fail(key, f"must be {show(want if isinstance(v, list) else want[0])} (the action unit it restates)")


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _range_text(lo, hi, lo_open, hi_open) -> str:
    if lo is not None and hi is not None:
        return f"allowed: {lo:g} {'<' if lo_open else '<='} value {'<' if hi_open else '<='} {hi:g}"
    if lo is not None:
        return f"must be {'>' if lo_open else '>='} {lo:g}"
    return "must be a finite number"


def check_meta(meta: dict, control_hz=None) -> None:
    """A policy meta the runtime can run (bookrl.export writes it; a hand-edited or truncated one is refused).
    control_hz: the runtime's rate where it overrides the meta's."""
    c = _Meta(meta)
    mode = c.get("controller_mode")
    if mode not in MODES:
        c.fail("controller_mode", "allowed: " + ", ".join(MODES))
    hz = _check_rates(c, control_hz)
    _check_action(c, mode)
    _check_release(c, hz)
    _check_nominal(c)
    c.number("observation.dim", OBS_DIM, OBS_DIM, what=f"must be {OBS_DIM} (bookrl.task.observation.OBS_DIM)")
    c.vector("observation.scales", OBS_DIM)
    c.number("seat_depth_m", 0, lo_open=True)
    c.vector("book_size_m", 3, what="must be a list of 3 finite numbers > 0: depth, thickness, height (m)")
    c.number("gripper.finger_max_m", 0, lo_open=True)


def _check_rates(c: _Meta, control_hz) -> float:
    """The config's rule (env.physics_hz, env.control_hz: integers >= 1, the physics a whole multiple); the runtime's own
    rate, where given, positive and finite. Returns the rate the runtime runs at."""
    what = "must be an integer >= 1 (Hz)"
    phys = c.number("rates.physics_hz", 1, what=what)
    ctrl = c.number("rates.control_hz", 1, what=what)
    if phys != int(phys):
        c.fail("rates.physics_hz", what)
    if ctrl != int(ctrl) or phys % ctrl:
        c.fail("rates.control_hz", f"{what}, dividing rates.physics_hz={show(phys)}")
    if control_hz is None:
        return float(ctrl)
    try:
        hz = float(control_hz) if not isinstance(control_hz, (bool, str)) else math.nan
    except (TypeError, ValueError):
        hz = math.nan
    if not (math.isfinite(hz) and hz > 0):
        fail("ResidualRuntime control_hz", control_hz, "must be a finite rate > 0 (Hz), or None for the meta's")
    return hz


def _check_action(c: _Meta, mode: str) -> None:
    c.number("action.dim", ACTION_DIM, ACTION_DIM, what=f"must be {ACTION_DIM} (bookrl.control.fusion.ACTION_DIM)")
    unit_m = c.vector("action.unit_m", 3, hi=MAX_UNIT_M, what=f"must be 3 per-step limits x, y, z in (0, {MAX_UNIT_M:g}] m")
    unit_deg = c.vector(
        "action.unit_deg", 2, hi=MAX_UNIT_DEG, what=f"must be 2 per-step limits yaw, pitch in (0, {MAX_UNIT_DEG:g}] deg"
    )
    unit = [float(v) for v in unit_m] + [float(v) for v in np.radians(unit_deg)]
    if c.get("action.unit", None) is not None:
        c.same("action.unit", unit)
    for key, want in zip(("x_m", "y_m", "z_m", "yaw_rad", "pitch_rad"), unit):
        c.same(f"per_step_limits.{key}", [want])
    c.number("per_step_limits.max_lead_m", 0, MAX_UNIT_M, lo_open=True)
    c.number("per_step_limits.max_lead_deg", 0, MAX_UNIT_DEG, lo_open=True)
    c.number("action.release_threshold", 0, 1, True, True, default=RELEASE_THRESHOLD)
    gate = c.flag("action.forward_gate")
    for key in ("release_floor", "release_at_rest"):
        c.flag(f"action.{key}")
    rule = FUSION_RULES[mode] + (f"; {FORWARD_GATE_RULE}" if gate else "")
    if c.get("action.fusion") != rule:
        c.fail("action.fusion", f"with controller_mode={show(mode)} and forward_gate={show(gate)} it must be {rule!r}")
    if c.get("action.release_ceiling_m", None) is not None:
        c.number("action.release_ceiling_m", what="must be a finite depth (m, slot frame), or null for no ceiling")
    _check_stuck_release(c)


def _check_fields(c: _Meta, node_type, prefix: str) -> None:
    """Each field's range as the config node declares it (a bookrl.config_fields.Number in its metadata), on the
    meta's value of it."""
    for f in dataclasses.fields(node_type):
        rule = f.metadata.get("check")
        if rule is not None:
            c.number(prefix + f.name, rule.lo, rule.hi, rule.lo_open, rule.hi_open, what=rule.what)


def _check_stuck_release(c: _Meta) -> None:
    """env.control.stuck_release's rule (StuckRelease's fields), where the meta has the rule on."""
    rule = c.get("action.stuck_release", None)
    if rule is None:
        return
    if not c.flag("action.stuck_release.enabled"):
        return
    _check_fields(c, StuckRelease, "action.stuck_release.")


def _check_release(c: _Meta, hz: float) -> None:
    """env.control.release's rule (all >= 0), and the scripted retreat no larger per step than an action unit may be."""
    for key in ("open_s", "retreat_s", "close_s", "retreat_m"):
        c.number(f"release.{key}", 0)
    script = ReleaseScript.from_cfg(c.get("release"), hz)
    step = script.retreat_m / script.retreat_steps
    if step > MAX_UNIT_M:
        c.fail(
            "release.retreat_m",
            f"with release.retreat_s={show(c.get('release.retreat_s'))} at {hz:g} Hz the retreat moves {step:.4g} m "
            f"per control step; at most {MAX_UNIT_M:g}",
        )


def _check_nominal(c: _Meta) -> None:
    """The nominal gains' ranges (NominalGains' fields, as the config declares them; hover_m: >= 0, as env.grasp's)."""
    fields = tuple(NominalGains.__dataclass_fields__)
    nominal = c.get("nominal")
    if not isinstance(nominal, dict):
        c.fail("nominal", "must be a JSON object")
    for key in nominal:
        if key not in fields:
            c.fail(f"nominal.{key}", "unknown key; allowed: " + ", ".join(fields))
    _check_fields(c, NominalGains, "nominal.")
