"""The controller of one control step (bookrl.control): the forward gate, the stuck release, the release floor and
the release ceiling beside the paper's fusion."""

from __future__ import annotations

import numpy as np
from omegaconf import OmegaConf

from bookrl.control.pipeline import Controller, ControllerSpec
from bookrl.task.slot_frame import TaskState
from tests.conftest import make_cfg

HOVER_M = 0.002


def _spec_of(*overrides: str, mode: str = "residual") -> ControllerSpec:
    """The controller of +experiment=residual with these overrides, at the tests' hover height; without the release
    ceiling unless an override names it (the books of these tests are pushed past the fingers' reach)."""
    if not any(o.startswith("env.control.release_ceiling.") for o in overrides):
        overrides = ("env.control.release_ceiling.enabled=false", *overrides)
    cfg = make_cfg("+experiment=residual", *overrides)
    env = OmegaConf.to_container(cfg.env, resolve=True)
    env["grasp"]["hover_m"] = HOVER_M
    return ControllerSpec.from_cfg(env, cfg.nominal, mode, cfg.robot.fingertip_ahead_m)


def _spec(forward_gate: bool, mode: str = "residual") -> ControllerSpec:
    return _spec_of(f"env.control.forward_gate={str(forward_gate).lower()}", mode=mode)


def _state(lead_depth, lateral, vertical) -> TaskState:
    """Books square to the slot (no yaw, no pitch), the tool on the book's centre line."""
    n = len(lead_depth)
    z = np.zeros(n)
    rot = np.repeat(np.eye(3)[None], n, axis=0)
    tool_rot = np.repeat(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])[None], n, axis=0)
    pos = np.stack([np.asarray(lead_depth) - 0.1, lateral, vertical], axis=1)
    return TaskState(
        np.asarray(lead_depth, float), np.asarray(lead_depth) - 0.2, np.asarray(lateral, float),
        np.asarray(vertical, float), z, z, z + 1.0, z, z, pos, rot, pos - [0.05, 0, 0], tool_rot,
    )  # fmt: skip


def _commands(spec, s, policy):
    ctrl = Controller(spec, len(s.lead_depth))
    ctrl.reset(np.arange(len(s.lead_depth)))
    return ctrl.command(s, np.full(len(s.lead_depth), 0.2), policy)


# three books: misaligned in height short of the mouth, misaligned inside the slot, aligned short of the mouth
STATE = dict(lead_depth=[-0.022, 0.030, -0.022], lateral=[0.0, 0.0, 0.0], vertical=[-0.004, -0.004, HOVER_M])
PUSH = np.array([[1.0, 0.3, -0.2, 0.1, -0.1, 0.0]] * 3)  # full forward speed, with corrections in y, z, yaw, pitch


def test_the_forward_gate_holds_a_misaligned_book_short_of_the_mouth_and_leaves_everything_else():
    s = _state(**STATE)
    paper = _commands(_spec(False), s, PUSH)
    gated = _commands(_spec(True), s, PUSH)
    nominal = _commands(_spec(True, mode="nominal"), s, PUSH)
    assert nominal.action[0, 0] == 0.0 and nominal.action[2, 0] > 0.0  # the nominal waits, then moves, on its gate
    assert paper.action[0, 0] == 1.0  # the paper's fusion lets the policy push the misaligned book
    assert gated.action[0, 0] == nominal.action[0, 0] == 0.0  # the gate holds it at the nominal's 0
    np.testing.assert_array_equal(gated.action[0, 1:], paper.action[0, 1:])  # every other column is the policy's
    np.testing.assert_array_equal(gated.action[1:], paper.action[1:])  # inside the slot / aligned: the paper's
    np.testing.assert_array_equal(gated.delta[1:], paper.delta[1:])


def test_the_forward_gate_never_holds_back_a_backward_step():
    s = _state(**STATE)
    back = PUSH * [-1.0, 1, 1, 1, 1, 1]
    np.testing.assert_array_equal(_commands(_spec(True), s, back).action, _commands(_spec(False), s, back).action)


def test_the_forward_gate_is_off_by_default_and_travels_in_the_policy_meta():
    cfg = make_cfg("+experiment=residual")
    default = ControllerSpec.from_cfg(
        OmegaConf.to_container(cfg.env, resolve=True), cfg.nominal, "residual", cfg.robot.fingertip_ahead_m
    )
    assert default.forward_gate is False
    for gate in (False, True):
        meta = _spec(gate).to_meta()
        assert meta["action"]["forward_gate"] is gate
        assert ControllerSpec.from_meta(meta, control_hz=60.0).forward_gate is gate
    old_meta = _spec(False).to_meta()
    del old_meta["action"]["forward_gate"]  # a policy exported before the gate existed
    assert ControllerSpec.from_meta(old_meta, control_hz=60.0).forward_gate is False


# ------------------------------------------------------------------ the stuck release (bookrl.control.stuck)


def _stuck_spec(enabled: bool = True, mode: str = "residual") -> ControllerSpec:
    return _spec_of(f"env.control.stuck_release.enabled={str(enabled).lower()}", mode=mode)


def _push_for(spec, depths, policy, steps, lateral=0.0):
    """Run `steps` commands with the perceived leading-face depths given per step ((steps, N) m); returns the step
    at which each robot's release started (-1: never) and whether the stuck rule made it."""
    n = depths.shape[1]
    ctrl = Controller(spec, n)
    ctrl.reset(np.arange(n))
    first, by_rule = np.full(n, -1), np.zeros(n, bool)
    for t in range(steps):
        act = policy[t] if policy.ndim == 3 else policy  # (N, 6), or per step (steps, N, 6)
        cmd = ctrl.command(_state(depths[t], np.full(n, lateral), np.full(n, HOVER_M)), np.full(n, 0.2), act)
        assert not (cmd.stuck_release & ~cmd.released).any()
        by_rule |= cmd.stuck_release
        first[(first < 0) & cmd.released] = t
        ctrl.advance(cmd.in_release)
    return first, by_rule


def test_the_stuck_release_releases_a_deep_book_that_is_pushed_but_no_longer_advances_and_nothing_else():
    spec = _stuck_spec()
    rule, hz = spec.stuck_release, spec.control_hz
    w = rule.window_steps(hz)
    steps = 3 * w
    t = np.arange(steps)[:, None]
    unit_x = spec.unit[0]
    depths = np.concatenate(
        [
            np.full((steps, 1), 0.105),  # deep and jammed: not advancing at all
            0.105 + t * unit_x * 0.9,  # deep and moving with the command
            np.full((steps, 1), 0.050),  # jammed, but too shallow to be released
            0.105 + t * unit_x * rule.progress_ratio * 1.01,  # just faster than the ratio
        ],
        axis=1,
    )
    push = np.tile([1.0, 0.0, 0.0, 0.0, 0.0, -1.0], (4, 1))  # full forward, the release vetoed by the policy
    first, by_rule = _push_for(spec, depths, push, steps)
    assert first[0] == w  # released as soon as a full window of pushing without progress is there
    assert (first[1:] == -1).all()
    assert by_rule.tolist() == [True, False, False, False]  # and the command says the rule made that release
    # off (the default, the paper's release): the jammed book is pushed until the episode ends
    assert (_push_for(_stuck_spec(False), depths, push, steps)[0] == -1).all()
    # not pushed (a misaligned book, which the nominal does not move forward, and no forward residual): not stuck
    assert (_push_for(spec, depths, push * [0, 1, 1, 1, 1, 1], steps, lateral=0.005)[0] == -1).all()
    # a release the policy asks for while the window is full is the policy's, not the rule's
    per_step = np.tile(push, (steps, 1, 1))
    per_step[w, :, -1] = 1.0
    first, by_rule = _push_for(spec, depths, per_step, steps)
    assert first[0] == w and not by_rule.any()


def test_the_stuck_release_window_restarts_at_every_reset_and_travels_in_the_policy_meta():
    spec = _stuck_spec()
    ctrl = Controller(spec, 2)
    ctrl.reset(np.arange(2))
    w = spec.stuck_release.window_steps(spec.control_hz)
    s = _state([0.105, 0.105], [0.0, 0.0], [HOVER_M, HOVER_M])
    push = np.tile([1.0, 0.0, 0.0, 0.0, 0.0, -1.0], (2, 1))
    for _ in range(w):
        ctrl.command(s, np.full(2, 0.2), push)
    ctrl.reset([1])  # robot 1 starts a new episode as robot 0's window is full
    cmd = ctrl.command(s, np.full(2, 0.2), push)
    assert cmd.released.tolist() == [True, False]
    meta = spec.to_meta()
    assert ControllerSpec.from_meta(meta, control_hz=60.0).stuck_release == spec.stuck_release
    assert ControllerSpec.from_meta(_stuck_spec(False).to_meta(), control_hz=60.0).stuck_release is None
    del meta["action"]["stuck_release"]  # a policy exported before the rule existed
    assert ControllerSpec.from_meta(meta, control_hz=60.0).stuck_release is None


# ------------------------------------------------------------------ the release floor (env.control.release_floor)


def _floor_spec(floor: bool, stuck: bool = False) -> ControllerSpec:
    return _spec_of(f"env.control.release_floor={str(floor).lower()}", f"env.control.stuck_release.enabled={str(stuck).lower()}")


def test_the_release_floor_holds_a_requested_release_until_the_nominal_release_depth_and_no_further():
    spec = _floor_spec(True)
    depth = spec.gains.release_depth_m
    # four aligned books: well short of the nominal's release depth, just short, at it, past it
    s = _state([depth - 0.010, depth - 1e-4, depth, depth + 0.010], [0.0] * 4, [HOVER_M] * 4)
    ask = np.tile([0.5, 0.0, 0.0, 0.0, 0.0, 1.0], (4, 1))  # the policy asks for the release
    veto = ask * [1, 1, 1, 1, 1, -1]  # the policy vetoes the nominal's release
    assert _commands(_spec(False), s, ask).released.tolist() == [True] * 4  # the paper: a_g releases anywhere
    assert _commands(spec, s, ask).released.tolist() == [False, False, True, True]
    assert not _commands(spec, s, veto).released.any()  # a delay (veto) stays the policy's
    # the actions themselves are the paper's: the floor only decides whether the phase changes
    np.testing.assert_array_equal(_commands(spec, s, ask).action, _commands(_spec(False), s, ask).action)


def test_the_release_floor_leaves_the_stuck_release_and_travels_in_the_policy_meta():
    spec = _floor_spec(True, stuck=True)
    w = spec.stuck_release.window_steps(spec.control_hz)
    depths = np.full((2 * w, 1), 0.105)  # jammed past the stuck rule's depth, short of the nominal's release depth
    first, by_rule = _push_for(spec, depths, np.array([[1.0, 0, 0, 0, 0, -1.0]]), 2 * w)
    assert first[0] == w and by_rule[0]
    assert _floor_spec(False).release_floor is False  # the default: the paper's fusion
    for floor in (False, True):
        meta = _floor_spec(floor).to_meta()
        assert meta["action"]["release_floor"] is floor
        assert ControllerSpec.from_meta(meta, control_hz=20.0).release_floor is floor
    del meta["action"]["release_floor"]  # a policy exported before the floor existed
    assert ControllerSpec.from_meta(meta, control_hz=20.0).release_floor is False


# ------------------------------------------------------------------ the release ceiling (env.control.release_ceiling)


def _ceiling_spec(enabled: bool) -> ControllerSpec:
    return _spec_of(f"env.control.release_ceiling.enabled={str(enabled).lower()}", "env.control.stuck_release.enabled=false")


def test_the_release_ceiling_releases_a_vetoed_book_once_the_fingertips_come_within_the_margin_of_the_mouth():
    spec = _ceiling_spec(True)
    cfg = make_cfg("+experiment=residual")
    tip, margin = cfg.robot.fingertip_ahead_m, cfg.env.control.release_ceiling.margin_m
    assert spec.release_ceiling_m == -(tip + margin)
    # _state puts the TCP 150 mm behind the leading face: four books whose TCP is short of the ceiling, just short,
    # just past it, well past it; the policy vetoes every release
    tcp_x = np.array([spec.release_ceiling_m - 0.010, spec.release_ceiling_m - 1e-4, spec.release_ceiling_m + 1e-4, -0.005])
    s = _state(tcp_x + 0.150, [0.0] * 4, [HOVER_M] * 4)
    np.testing.assert_allclose(s.tcp_pos[:, 0], tcp_x)
    veto = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, -1.0], (4, 1))
    cmd = _commands(spec, s, veto)
    assert cmd.released.tolist() == [False, False, True, True]
    assert cmd.ceiling_release.tolist() == [False, False, True, True] and not cmd.stuck_release.any()
    assert not _commands(_ceiling_spec(False), s, veto).released.any()  # the paper: the veto holds
    # a release the policy asks for is the policy's, not the ceiling's
    ask = veto * [1, 1, 1, 1, 1, -1]
    assert not _commands(spec, s, ask).ceiling_release.any()


def test_the_release_ceiling_and_the_release_at_rest_travel_in_the_policy_meta():
    for enabled in (False, True):
        spec = _spec_of(
            f"env.control.release_ceiling.enabled={str(enabled).lower()}", f"env.control.release_at_rest={str(enabled).lower()}"
        )
        back = ControllerSpec.from_meta(spec.to_meta(), control_hz=60.0)
        assert back.release_ceiling_m == spec.release_ceiling_m and (back.release_ceiling_m is None) is not enabled
        assert back.release_at_rest is enabled
    meta = spec.to_meta()
    del meta["action"]["release_ceiling_m"], meta["action"]["release_at_rest"]  # a policy exported before them
    back = ControllerSpec.from_meta(meta, control_hz=60.0)
    assert back.release_ceiling_m is None and back.release_at_rest is False
