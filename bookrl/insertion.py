"""The batched insertion task: N scenes stepped together, numpy in and out.

One control step: task state -> nominal + policy fusion (or the scripted release) -> commanded
TCP pose -> ONE batched DLS IK call -> joint targets -> physics in the worker processes -> task
state, reward terms, success counter, failure classification. The TorchRL env (`bookrl.env`) is
a thin wrapper around this class.
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np

from bookrl.configview import ConfigView
from bookrl.control.drive import servo_torque_caps
from bookrl.control.fusion import MODES
from bookrl.control.pipeline import RELEASED_BY_CEILING, RELEASED_BY_STUCK_RULE, Controller, ControllerSpec
from bookrl.control.targets import apply_increment, clamp_lead, reset_to_measured
from bookrl.errors import require
from bookrl.inputs import check_action
from bookrl.kinematics import Kinematics, set_single_thread
from bookrl.robot import RobotSpec
from bookrl.scenario import ScenarioStream, take, validate
from bookrl.shelf import neighbour_rows, shelf_layout, slot_frames
from bookrl.sim.pool import ScenePool
from bookrl.sim.pool_cache import ScenePools
from bookrl.sim.setup import SceneSetups, settle_substeps
from bookrl.task.book_pose import PerceivedBook, book_pose_of
from bookrl.task.disturbance import NeighboursNow, slot_frame_faces
from bookrl.task.observation import observation
from bookrl.task.phase import PHASE_GRASPED, PHASE_POST
from bookrl.task.reward import reward_terms
from bookrl.task.slip import InHandSlip
from bookrl.task.slot_frame import rot_to_quat, seated_lead_depth, task_state
from bookrl.task.start_pose import StartPosePlanner
from bookrl.task.success import SuccessThresholds, classify, evaluate_success
from bookrl.task.terminations import FaultThresholds, terminations
from bookrl.task.verdict import Verdicts

# Per-episode numbers (InsertionTask.metrics, the env's "metrics" keys): true-slot-frame errors, release depth
# and whether the stuck rule made the release (1.0; bookrl.control.stuck), what the movable neighbours went
# through (bookrl.task.verdict.Verdicts.metrics: largest displacement mm and tilt deg, most knocked off the
# board at once; all 0 with fixed neighbours), the lateral margins in the original slot and in the final gap
# (mm, >= 0 inside), the contact-fidelity maxima (bookrl.sim.contacts) and the largest in-hand slip while
# grasped (bookrl.task.slip).
METRICS = (
    "lead_depth_mm",
    "rear_depth_mm",
    "lateral_mm",
    "vertical_mm",
    "yaw_deg",
    "upright",
    "release_depth_mm",
    "released_stuck",
    "neighbour_disp_mm",
    "neighbour_tilt_deg",
    "neighbours_knocked_off",
    "lateral_margin_mm",
    "gap_margin_mm",
    "lateral_overlap_mm",
    "vertical_overlap_mm",
    "peak_force_n",
    "max_slip_mm",
)


def _check_sizes(env_cfg, mode: str):
    """(num_envs, num_workers, physics_hz, control_hz) after the checks a task needs (the CLI's schema
    makes them earlier, with the same messages)."""
    require(mode in MODES, f"controller mode '{mode}' unknown; allowed: {', '.join(MODES)}")
    n, w = int(env_cfg.num_envs), int(env_cfg.num_workers)
    require(n > 0, f"env.num_envs={n} not allowed; must be a positive integer")
    require(w >= 0, f"env.num_workers={w} not allowed; must be >= 0 (0 = in-process)")
    phys, ctrl = int(env_cfg.physics_hz), int(env_cfg.control_hz)
    require(
        phys > 0 and ctrl > 0 and phys % ctrl == 0,
        f"env.physics_hz={phys} / env.control_hz={ctrl}: physics rate must be a positive multiple of the control rate",
    )
    validate(float(env_cfg.clearance_mm) / 1000.0, float(env_cfg.perturbation_scale), str(env_cfg.curriculum_stage))
    return n, w, phys, ctrl


class Releases:
    """Per scene, the episode's release: the true leading-face depth it came at (m, NaN before it) and which rule
    made it (RELEASED_BY_STUCK_RULE: bookrl.control.stuck; RELEASED_BY_CEILING: env.control.release_ceiling; else 0)."""

    def __init__(self, n: int):
        self.depth, self.by_rule = np.full(n, np.nan), np.zeros(n)

    def reset(self, idx) -> None:
        self.depth[idx], self.by_rule[idx] = np.nan, 0.0

    def record(self, cmd, lead_depth: np.ndarray) -> None:
        """A step's Command (bookrl.control.pipeline) and the true leading-face depth it was given at."""
        self.depth[cmd.released] = lead_depth[cmd.released]
        self.by_rule[cmd.stuck_release] = RELEASED_BY_STUCK_RULE
        self.by_rule[cmd.ceiling_release] = RELEASED_BY_CEILING


class StepReward:
    """The reward of a control step (bookrl.task.reward): its named terms from what changed since the previous step
    (insertion depth, the episode's deepest lateral overlap), whose values it keeps per scene."""

    def __init__(self, weights: dict, n: int):
        self.w, self.prev_depth, self.prev_overlap = weights, np.zeros(n), np.zeros(n)

    def reset(self, idx, lead_depth: np.ndarray) -> None:
        self.prev_depth = lead_depth.copy()
        self.prev_overlap[idx] = 0.0  # the contact probe's maxima count from the reset (bookrl.sim.scene)

    def terms(self, s, seat_depth, phase, newly, failed, residual, slip_growth, overlap) -> dict:
        """overlap: the episode's deepest lateral overlap so far (m, per scene; None when not measured)."""
        overlap = np.zeros_like(self.prev_overlap) if overlap is None else overlap
        growth, self.prev_overlap = overlap - self.prev_overlap, overlap.copy()
        terms = reward_terms(
            self.w, self.prev_depth, s.lead_depth, seat_depth, s, phase, newly, failed, residual, slip_growth, growth
        )
        self.prev_depth = s.lead_depth.copy()
        return terms


def episode_metrics(s, releases: Releases, verdicts: dict, contact, max_slip) -> dict:
    """METRICS per scene from the true-frame task state, the releases,
    Verdicts.metrics (the neighbours, the lateral margins), the contact maxima (N, 3: lateral / vertical
    overlap m, shelf force N; None when env.contact.metrics is off: NaN) and the largest in-hand slip (m)."""
    if contact is None:
        contact = np.full((len(releases.depth), 3), np.nan)
    return {
        "lead_depth_mm": s.lead_depth * 1000,
        "rear_depth_mm": s.rear_depth * 1000,
        "lateral_mm": s.lateral * 1000,
        "vertical_mm": s.vertical * 1000,
        "yaw_deg": np.degrees(s.yaw),
        "upright": s.upright,
        "release_depth_mm": releases.depth * 1000,
        "released_stuck": releases.by_rule.copy(),
        **verdicts,
        "lateral_overlap_mm": contact[:, 0] * 1000,
        "vertical_overlap_mm": contact[:, 1] * 1000,
        "peak_force_n": contact[:, 2],
        "max_slip_mm": max_slip * 1000,
    }


def _scene_setups(rows: dict, layouts, start, shelf_cfg) -> SceneSetups:
    """What the scenes are reset to: robot joints, book pose and body, neighbours, walls (k conditions)."""
    return SceneSetups(
        q0=start.q,
        book_pos_m=start.book_pos,
        book_quat=rot_to_quat(start.book_rot),
        book_size_m=rows["book_size"],
        book_mass_kg=rows["book_mass"],
        book_friction=rows["book_friction"],
        neighbours=np.stack([neighbour_rows(take(rows, i), layouts[i], shelf_cfg) for i in range(len(layouts))]),
        wall_faces_y_m=np.array([lay.wall_faces_y_m for lay in layouts]),
    )


class InsertionTask:
    def __init__(self, robot: RobotSpec, env_cfg, nominal_cfg, mode: str, seed: int = 0, pools: ScenePools | None = None):
        n, w, phys, ctrl = _check_sizes(env_cfg, mode)
        set_single_thread()
        # Plain read-only view: OmegaConf attribute access cost ~2.5 ms per reset row (measured), most of
        # the main process's reset work.
        self.robot, self.cfg, self.n = robot, ConfigView.of(env_cfg), n
        self.n_sub = phys // ctrl
        self.control_hz = ctrl
        self.max_steps = int(round(float(env_cfg.episode_s) * ctrl))
        c = env_cfg.control
        self.max_lead_m, self.max_lead_rad = float(c.max_lead_m), np.radians(float(c.max_lead_deg))
        self.ctrl = Controller(ControllerSpec.from_cfg(env_cfg, nominal_cfg, mode, robot.fingertip_ahead_m), n)
        self.thresholds = SuccessThresholds.from_cfg(env_cfg.success)
        self.faults = FaultThresholds.from_cfg(env_cfg.fault)
        self.verdicts = Verdicts.for_env(n, env_cfg, self.thresholds)
        self.reward = StepReward(dict(env_cfg.reward), n)
        self.kin = Kinematics(robot, float(c.ik_damping))
        self.stream = ScenarioStream(self.cfg, seed, robot.dof)  # training conditions (seeded)
        self.start_pose = StartPosePlanner(robot, self.kin, self.cfg)
        self.pool = pools.get(robot, self.cfg.plain(), n, w) if pools else ScenePool(robot, self.cfg.plain(), n, w)
        self.seen_book = PerceivedBook(book_pose_of(self.cfg), n)  # env.observation.book_pose
        self.L = self.pool.layout
        self.timers = defaultdict(float)  # seconds spent per stage (the benchmark reports them)
        self._alloc()

    # ------------------------------------------------------------------ setup
    def _alloc(self):
        n = self.n
        z = lambda *shape: np.zeros((n,) + shape)  # noqa: E731
        self.steps = np.zeros(n, int)
        self.releases = Releases(n)
        self.slot_origin, self.slot_width, self.slot_depth = z(3), z(), z()
        # Perceived slot frame (controller + observation): origin and axes in the world.
        self.est_origin, self.est_rot = z(3), np.tile(np.eye(3), (n, 1, 1))
        self.seat_depth, self.book_size = z(), z(3)
        self.slip = InHandSlip(n)  # the book in the hand: where it sat at the start, how far it has moved
        self.tgt_pos, self.tgt_rot = z(3), np.tile(np.eye(3), (n, 1, 1))
        self.state = np.zeros((n, self.L.size))
        self.slot_index = np.zeros(n, int)
        self.ready = False  # a first reset has placed every scene
        self.prev_book_pos = z(3)  # book centre at the previous control step (speed check)

    # ------------------------------------------------------------------ reset
    def reset(self, mask: np.ndarray | None = None, rows: dict | None = None) -> np.ndarray:
        """Reset the masked scenes to `rows` (one scenario row per masked scene) or to sampled rows."""
        t_reset = time.perf_counter()
        mask = np.ones(self.n, bool) if mask is None else np.asarray(mask, bool)
        idx = np.flatnonzero(mask)
        if len(idx) == 0:
            return self.observe()
        rows = self.stream.next(len(idx)) if rows is None else rows
        k, env = len(idx), self.cfg
        sh = env.shelf
        layouts = [shelf_layout(take(rows, i), sh) for i in range(k)]
        origin, est_origin, est_rot = slot_frames(layouts, rows, sh)
        size = rows["book_size"]
        start = self.start_pose.plan(rows, est_origin, est_rot)
        state = self.pool.reset(mask, _scene_setups(rows, layouts, start, sh))
        self.state[idx] = state[idx]
        self.slot_origin[idx] = origin
        self.est_origin[idx], self.est_rot[idx] = est_origin, est_rot
        self.slot_width[idx] = np.array([lay.slot_width_m for lay in layouts])
        self.slot_depth[idx] = float(sh.slot_depth_m)
        self.seat_depth[idx] = seated_lead_depth(size[:, 0], float(env.seat_depth_m), float(env.book.depth_m))
        self.book_size[idx] = size
        self.slot_index[idx] = rows["slot_index"]
        self.ctrl.reset(idx)
        self.steps[idx] = 0
        self.verdicts.reset(idx)
        self.releases.reset(idx)
        self.ready = True
        self._kinematics(reset_idx=idx)
        self.tgt_pos[idx], self.tgt_rot[idx] = self.tcp_pos[idx], self.tcp_rot[idx]
        self.reward.reset(idx, self.true_state.lead_depth)
        self.prev_book_pos[idx] = self.true_state.book_pos[idx]
        offset = None if settle_substeps(env) else start.book_in_tcp  # settled: slip from where it sits
        self.slip.reset(idx, offset, self.true_state, self.tcp_rot, self.phase == PHASE_GRASPED)
        self.timers["reset"] += time.perf_counter() - t_reset
        return self.observe()

    def set_idle(self, idle: np.ndarray | None) -> None:
        """Scenes with nothing left to run (idle, N bools; None = none): their physics is not stepped, their
        state stays as it is (an evaluation's last episodes then cost only their own scenes' physics)."""
        self.pool.set_active(True if idle is None else ~np.asarray(idle, bool))

    # ------------------------------------------------------------------ state
    def _kinematics(self, reset_idx=None):
        t0 = time.perf_counter()
        q = self.state[:, self.L.q]
        self.tcp_pos, self.tcp_rot, self.J = self.kin.fk_jacobian(q)
        self.timers["kinematics"] += time.perf_counter() - t0
        s = self.state
        book_pos, book_quat = s[:, self.L.book_pos], s[:, self.L.book_quat].copy()
        bad = ~np.all(np.isfinite(book_quat), axis=1) | (np.linalg.norm(book_quat, axis=1) < 1e-9)
        book_quat[bad] = (0.0, 0.0, 0.0, 1.0)  # blown-up scene: flagged as a fault in _outcome
        # True slot frame and book pose: success, failure, reward. Perceived (seen) frame and the book pose the
        # robot has (bookrl.task.book_pose; from_tcp records the grasp of the scenes just reset): observation, control.
        self.true_state = task_state(book_pos, book_quat, self.tcp_pos, self.tcp_rot, self.slot_origin, self.book_size)
        seen_pos, seen_quat = self.seen_book(
            book_pos, book_quat, self.tcp_pos, self.tcp_rot, self.phase == PHASE_GRASPED, reset_idx
        )
        self.seen_state = task_state(
            seen_pos, seen_quat, self.tcp_pos, self.tcp_rot, self.est_origin, self.book_size, self.est_rot
        )

    @property
    def controller_mode(self) -> str:
        return self.ctrl.spec.mode

    @property
    def phase(self) -> np.ndarray:
        """(N,) task phase per scene: 0 grasped, 0.5 scripted release, 1 post-release seating."""
        return self.ctrl.phase

    def opening(self) -> np.ndarray:
        return np.sum(self.state[:, self.L.fingers], axis=1) / (2.0 * self.robot.finger_max_m)

    def observe(self) -> np.ndarray:
        return observation(self.seen_state, self.phase, self.opening(), self.seat_depth)

    def nominal(self) -> np.ndarray:
        return self.ctrl.nominal(self.seen_state, self.seat_depth)

    # ------------------------------------------------------------------ step
    def step(self, policy_action: np.ndarray):
        """policy_action (N,6) in [-1,1] (ignored in nominal mode) -> obs, reward, terms, terminated, truncated, info.
        Order: controller command (perceived frame) -> commanded TCP target (accumulated, lead clamped; from the measured
        pose at a release at rest) -> one batched DLS IK step -> physics (servo torque caps if configured) -> outcome."""
        policy_action = np.clip(check_action(policy_action, self.n, ready=self.ready), -1.0, 1.0)
        cmd = self.ctrl.command(self.seen_state, self.seat_depth, policy_action)
        self.releases.record(cmd, self.true_state.lead_depth)
        d = cmd.delta
        if self.ctrl.spec.release_at_rest:  # the release starts from where the arm is, not from the push's lead
            reset_to_measured(self.tgt_pos, self.tgt_rot, self.tcp_pos, self.tcp_rot, cmd.released)
        tgt_pos, tgt_rot = apply_increment(self.tgt_pos, self.tgt_rot, d[:, :3], d[:, 3], d[:, 4], self.est_rot)
        self.tgt_pos, self.tgt_rot = clamp_lead(tgt_pos, tgt_rot, self.tcp_pos, self.tcp_rot, self.max_lead_m, self.max_lead_rad)
        q = self.state[:, self.L.q]
        q_cmd = self.kin.dls_step(q, self.tcp_pos, self.tcp_rot, self.J, self.tgt_pos, self.tgt_rot)
        tau_max = servo_torque_caps(self.J, self.cfg.control.drive)
        t0 = time.perf_counter()
        self.state = self.pool.step(q_cmd, cmd.grip, self.n_sub, tau_max)
        self.timers["physics_and_ipc"] += time.perf_counter() - t0
        self.steps += 1
        self.ctrl.advance(cmd.in_release)
        return self._outcome(policy_action if self.controller_mode != "nominal" else np.zeros_like(policy_action))

    def _outcome(self, residual):
        """After the physics: terminations, the two success verdicts (bookrl.task.verdict), reward, failure mode."""
        self._kinematics()
        s, th = self.true_state, self.thresholds
        finite, grasped = np.all(np.isfinite(self.state), axis=1), self.phase == PHASE_GRASPED
        slip = self.slip.update(s, self.tcp_rot, grasped)
        ends = terminations(s, finite, self.prev_book_pos, self.control_hz, slip, grasped, self.faults)
        self.prev_book_pos = s.book_pos.copy()
        fault, failed = ends.fault, ends.dropped | ends.grasp_lost
        released = self.phase >= PHASE_POST
        st, L = self.state, self.L
        faces = slot_frame_faces(st[:, L.gap_faces], self.slot_origin)
        now = NeighboursNow(st[:, L.neigh_disp], st[:, L.neigh_tilt], st[:, L.neigh_off], faces)
        paper = evaluate_success(s, released, self.slot_width, self.slot_depth, th)
        overlap = st[:, L.contact][:, 0] if self.cfg.contact.metrics else None  # the episode's deepest (m)
        v = self.verdicts.update(paper, s, self.book_size, now, fault | failed, overlap)
        if self.verdicts.dynamic and v.newly.any():  # fixed neighbours freeze nothing: no metrics to compute
            self.verdicts.freeze(v.newly, self._live_metrics(), self.steps)
        success, check = v.success, v.check
        slip_growth = self.slip.now - self.slip.prev
        terms = self.reward.terms(s, self.seat_depth, self.phase, v.newly, failed, residual, slip_growth, overlap)
        reward = np.sum(list(terms.values()), axis=0)
        terminated = v.decided | fault | failed
        truncated = (self.steps >= self.max_steps) & ~terminated
        depth, lim = np.nan_to_num(self.releases.depth, nan=-1.0), th.insufficient_depth_release_m
        mode = classify(
            success, fault, ends.dropped, ends.grasp_lost, released, depth, check.flags, lim, v.disturbed, v.penetrated
        )
        obs = self.observe()
        if np.any(fault):  # a blown-up scene must not poison the batch (NaN observation / reward)
            obs = np.where(fault[:, None], np.nan_to_num(obs, nan=0.0, posinf=1.0, neginf=-1.0), obs)
            reward = np.where(np.isfinite(reward), reward, 0.0)
        info = {"failure_mode": mode, "success": success, "success_paper": v.success_paper, "flags": check.flags}
        return obs, reward, terms, terminated, truncated, {**info, "steps": self.episode_steps()}

    def _live_metrics(self) -> dict:
        contact = self.state[:, self.L.contact] if self.cfg.contact.metrics else None
        return episode_metrics(self.true_state, self.releases, self.verdicts.metrics(), contact, self.slip.max)

    def metrics(self) -> dict:
        """The episode's numbers so far, per scene (the env's "metrics"; at a done step, the episode's final ones:
        with movable neighbours those of the step its verdict was reached at, bookrl.task.verdict)."""
        return self.verdicts.judged_metrics(self._live_metrics())

    def episode_steps(self) -> np.ndarray:
        """Control steps of each episode so far (as judged, like metrics)."""
        return self.verdicts.judged_steps(self.steps)

    def render(self, i: int, **kwargs) -> np.ndarray:
        return self.pool.render(int(i), **kwargs)

    def close(self):
        self.pool.close()  # a pool of ScenePools (bookrl.sim.pool_cache) stays open until its `with` block ends
