"""Typed configuration schema: Hydra structured configs for every group, and one validation pass.

The dataclasses below give every key of `conf/` its type; `conf/config.yaml` lists `bookrl_schema`
first in its defaults, so Hydra merges each group's YAML onto these typed nodes and OmegaConf
rejects wrong types (`env.control_hz=60.5`, `eval.n=true`, `env.clearance_mm=abc`) and unknown keys
while composing. Default VALUES live in the YAML files only: a field is `MISSING` here when every
YAML option of its group sets it. Fields with a default here are those some option of a group
leaves out (e.g. `logger.project`, only in wandb.yaml; the protocol variants' own keys) and the
keys other work adds to `conf/env/default.yaml` (`env.contact`, `env.control.drive`): those must
exist in the schema before the YAML gains them, so they carry neutral defaults (null / false / {}).

`validate(cfg)` is the range pass that types cannot express (rates divide, counts positive,
fractions in [0, 1], seeds in [0, 2^32), bank names exist, a frozen bank's fixed conditions not
overridden). Every command runs it before building any scene; each failure is one line naming
the key, the value and what is allowed (`BookRLError`, exit code 2 at the command line).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from bookrl.errors import BookRLError
from bookrl.scenario import PAIRED_SLOT_ERRORS
from bookrl.task.book_pose import book_pose_mode

SCHEMA_NAME = "bookrl_schema"
SEED_MAX = 2**32
UPDATE_PRECISIONS = ("auto", "fp32", "bf16")  # train.precision (bookrl.training.update_dtype)


# ------------------------------------------------------------------ robot


@dataclass
class RobotConfig:
    name: str = MISSING
    urdf: str = MISSING
    base_position: List[float] = MISSING
    tcp_link: str = MISSING
    arm_joints: List[str] = MISSING
    finger_joints: List[str] = MISSING
    finger_max_m: float = MISSING
    fingertip_ahead_m: float = MISSING
    finger_force_n: float = MISSING
    joint_lower: List[float] = MISSING
    joint_upper: List[float] = MISSING
    joint_max_velocity: List[float] = MISSING
    joint_max_force: List[float] = MISSING
    tcp_up_axis: str = MISSING
    ready_q: List[float] = MISSING


# ------------------------------------------------------------------ env


@dataclass
class BookRangesConfig:
    depth_m: List[float] = MISSING
    height_m: List[float] = MISSING
    thickness_m: List[float] = MISSING
    density_kg_m3: List[float] = MISSING
    lateral_friction: List[float] = MISSING


@dataclass
class BookConfig:
    depth_m: float = MISSING
    height_m: float = MISSING
    thickness_m: float = MISSING
    mass_kg: float = MISSING
    lateral_friction: float = MISSING
    spinning_friction: float = MISSING
    randomize: bool = MISSING
    max_hold_torque_per_mu_nm: Optional[float] = None
    ranges: BookRangesConfig = field(default_factory=BookRangesConfig)


@dataclass
class ShelfConfig:
    slot_depth_m: float = MISSING
    mouth_x_m: float = MISSING
    board_top_z_m: float = MISSING
    num_locations: int = MISSING
    lateral_friction: float = MISSING
    neighbour_thickness_m: List[float] = MISSING
    neighbour_height_m: List[float] = MISSING
    neighbour_recess_m: List[float] = MISSING
    other_gap_m: List[float] = MISSING
    neighbour_mass_kg: float = MISSING
    movable_per_side: Optional[int] = None
    wall_gap_m: float = MISSING
    spine_radius_m: float = MISSING
    board_width_m: float = MISSING
    base_board_thickness_m: float = MISSING
    base_board_overhang_m: float = MISSING
    back_board_thickness_m: float = MISSING
    back_board_height_m: float = MISSING
    wall_thickness_m: float = MISSING
    wall_height_m: float = MISSING
    floor_z_m: float = MISSING


@dataclass
class GraspConfig:
    rear_face_behind_tcp_m: float = MISSING
    finger_lateral_friction: float = MISSING
    finger_spinning_friction: float = MISSING
    hover_m: float = MISSING
    finger_coupling_max_force_n: float = MISSING
    finger_coupling_erp: float = MISSING
    finger_position_gain: float = MISSING
    pad_stiffness: Optional[float] = None
    pad_damping: Optional[float] = None
    settle_s: float = 0.0


@dataclass
class StartConfig:
    standoff_m: float = MISSING


@dataclass
class PerturbationConfig:
    depth_m: float = MISSING
    lateral_m: float = MISSING
    vertical_m: float = MISSING
    yaw_deg: float = MISSING
    pitch_deg: float = MISSING
    roll_deg: float = MISSING
    grasp_depth_m: float = MISSING
    grasp_vertical_m: float = MISSING
    grasp_pitch_deg: float = MISSING
    joint_rad: float = MISSING
    slot_lateral_m: float = MISSING
    slot_yaw_deg: float = MISSING


@dataclass
class ObservationConfig:
    book_pose: Any = MISSING  # true | from_tcp (a boolean or a string: bookrl.task.book_pose.book_pose_mode)


@dataclass
class ReleaseConfig:
    open_s: float = MISSING
    retreat_s: float = MISSING
    retreat_m: float = MISSING
    close_s: float = MISSING


@dataclass
class DriveConfig:
    """The arm's position servo (conf/env/default.yaml)."""

    gravity_compensation: bool = MISSING
    wrench_limit: Optional[List[float]] = None  # 6 values: force (N) x, y, z, torque (N m) x, y, z
    torque_floor_nm: float = MISSING
    substep_ramp: bool = False  # the servo target ramps over the substeps (configs written before it: jumps)


@dataclass
class ReleaseCeilingConfig:
    enabled: bool = False  # configs written before it: no ceiling
    margin_m: float = 0.010


@dataclass
class StuckReleaseConfig:
    enabled: bool = MISSING
    window_s: float = MISSING
    min_push_m: float = MISSING
    progress_ratio: float = MISSING
    min_depth_m: float = MISSING


@dataclass
class ControlConfig:
    unit_m: List[float] = MISSING
    unit_deg: List[float] = MISSING
    max_lead_m: float = MISSING
    max_lead_deg: float = MISSING
    ik_damping: float = MISSING
    start_ik_damping: float = MISSING
    position_gain: float = MISSING
    forward_gate: bool = MISSING
    release_floor: bool = MISSING
    stuck_release: StuckReleaseConfig = field(default_factory=StuckReleaseConfig)
    release_ceiling: ReleaseCeilingConfig = field(default_factory=lambda: ReleaseCeilingConfig())
    release_at_rest: bool = False  # configs written before it: the release starts from the push's lead
    release: ReleaseConfig = field(default_factory=ReleaseConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)


@dataclass
class ContactConfig:
    """Contact model and its measurement (values in conf/env/default.yaml; experiments/contact_fidelity/notes.md)."""

    metrics: bool = MISSING
    erp: float = MISSING
    contact_erp: float = MISSING
    solver_residual_threshold: float = MISSING
    engine: Dict[str, Any] = field(default_factory=dict)  # extra setPhysicsEngineParameter keywords
    static_maximal: bool = MISSING
    dynamic_maximal: bool = MISSING
    book_shape: str = MISSING
    book_margin_m: float = MISSING
    box_contacts: str = MISSING
    book_stiffness: Optional[float] = None
    book_damping: Optional[float] = None


@dataclass
class FaultConfig:
    max_book_speed_mps: float = MISSING
    max_book_distance_m: float = MISSING
    drop_slip_m: float = MISSING
    drop_below_m: float = MISSING
    topple_upright_max_dot: float = MISSING


@dataclass
class DisturbanceConfig:
    topple_tilt_deg: float = MISSING
    max_displacement_mm: Optional[float] = None


@dataclass
class SuccessConfig:
    rear_outside_max_m: float = MISSING
    lead_from_back_max_m: float = MISSING
    lateral_tolerance_m: float = MISSING
    vertical_max_m: float = MISSING
    yaw_max_deg: float = MISSING
    upright_min_dot: float = MISSING
    hold_updates: int = MISSING
    insufficient_depth_release_m: float = MISSING
    max_overlap_mm: Optional[float] = None


@dataclass
class RewardConfig:
    progress_per_mm: float = MISSING
    lateral_per_mm: float = MISSING
    lateral_post_per_mm: float = MISSING
    vertical_per_mm: float = MISSING
    yaw_per_deg: float = MISSING
    success_bonus: float = MISSING
    drop_penalty: float = MISSING
    action_l2: float = MISSING
    slip_per_mm: float = MISSING
    overlap_per_mm: float = MISSING


@dataclass
class EnvConfig:
    num_envs: int = MISSING
    num_workers: int = MISSING
    physics_hz: int = MISSING
    control_hz: int = MISSING
    episode_s: float = MISSING
    clearance_mm: float = MISSING
    perturbation_scale: float = MISSING
    curriculum_stage: str = MISSING
    neighbours: str = MISSING
    visuals: bool = MISSING
    solver_iterations: int = MISSING
    book: BookConfig = field(default_factory=BookConfig)
    shelf: ShelfConfig = field(default_factory=ShelfConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    start: StartConfig = field(default_factory=StartConfig)
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    narrow_factor: float = MISSING
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    fault: FaultConfig = field(default_factory=FaultConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    seat_depth_m: float = MISSING
    success: SuccessConfig = field(default_factory=SuccessConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)


# ------------------------------------------------------------------ the other groups


@dataclass
class NominalConfig:
    gain: float = MISSING
    gate_lateral_m: float = MISSING
    gate_vertical_m: float = MISSING
    gate_yaw_deg: float = MISSING
    gate_pitch_deg: float = MISSING
    forward_max: float = MISSING
    forward_min: float = MISSING
    release_depth_m: float = MISSING
    push_forward: float = MISSING


@dataclass
class ControllerConfig:
    mode: str = MISSING


@dataclass
class EvalConfig:
    bank: str = MISSING
    n: Optional[int] = MISSING
    policy: str = MISSING
    release_action: str = MISSING
    progress: bool = MISSING


@dataclass
class CurriculumConfig:
    switch_frac: float = MISSING


@dataclass
class TrainConfig:
    num_envs: int = MISSING
    rollout_steps: int = MISSING
    frames_per_batch: int = MISSING
    total_frames: int = MISSING
    epochs: int = MISSING
    minibatch_size: int = MISSING
    lr: float = MISSING
    adam_eps: float = MISSING
    gamma: float = MISSING
    gae_lambda: float = MISSING
    clip_epsilon: float = MISSING
    entropy_coeff: float = MISSING
    critic_coeff: float = MISSING
    loss_critic_type: str = MISSING
    normalize_advantage: bool = MISSING
    max_grad_norm: float = MISSING
    hidden: List[int] = MISSING
    init_std: float = MISSING
    init_std_release: float = MISSING
    last_layer_gain: float = MISSING
    obs_clip: float = MISSING
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    trailing_frames: int = MISSING
    log_every_batches: int = MISSING
    checkpoint_every_frames: int = MISSING
    eval_every_frames: int = MISSING
    eval_bank: str = MISSING
    eval_n: int = MISSING
    torch_threads: int = MISSING
    precision: str = MISSING


@dataclass
class LoggerConfig:
    backend: str = MISSING
    project: Optional[str] = None  # wandb only (conf/logger/wandb.yaml sets it)
    offline: Optional[bool] = None  # wandb only


@dataclass
class BenchConfig:
    warmup_steps: int = MISSING
    steps: int = MISSING
    reference: List[str] = field(default_factory=list)  # overrides of a reference model measured alongside
    repeats: int = MISSING
    contact_metrics: bool = MISSING
    mode: str = MISSING
    dynamic_steps: int = MISSING
    train_batches: int = MISSING


@dataclass
class CameraConfig:
    distance: float = MISSING
    yaw: float = MISSING
    pitch: float = MISSING


@dataclass
class RolloutConfig:
    ids: Any = MISSING  # a list of condition ids (a single id is accepted too)
    format: str = MISSING
    every: int = MISSING
    width: int = MISSING
    height: int = MISSING
    side_by_side: bool = MISSING
    keyframes: bool = MISSING
    num_keyframes: int = MISSING
    overlay: bool = MISSING
    ghost: bool = MISSING
    hold_s: float = MISSING
    camera: CameraConfig = field(default_factory=CameraConfig)


@dataclass
class ProtocolPoint:
    x: float = MISSING
    bank: str = MISSING
    paper: Dict[str, Optional[float]] = field(default_factory=dict)


@dataclass
class ProtocolRun:
    controller: str = MISSING
    checkpoints: Any = None  # a list of checkpoint paths (usually "${protocol.residual}")


@dataclass
class ProtocolConfig:
    """Union of the bank protocols' keys and the paired protocol's keys (each file sets its own)."""

    name: str = MISSING
    n: Optional[int] = None
    residual: Any = field(default_factory=list)  # checkpoint paths (a single path is accepted too)
    ppo_only: Any = field(default_factory=list)
    # bank protocols
    figure: Optional[str] = None
    title: Optional[str] = None
    sweep: Optional[str] = None
    xlabel: Optional[str] = None
    points: List[ProtocolPoint] = field(default_factory=list)
    point: Optional[float] = None
    runs: List[ProtocolRun] = field(default_factory=list)
    # paired protocol
    levels: List[str] = field(default_factory=list)
    clearances_mm: List[float] = field(default_factory=list)
    locations: List[int] = field(default_factory=list)
    lateral_mm: Optional[float] = None
    yaw_deg: Optional[float] = None
    seed: Optional[int] = None
    shared_layout: Optional[bool] = None
    slot_error: Optional[str] = None  # none | drawn (scenario.PAIRED_SLOT_ERRORS)
    controller_a: Optional[str] = None
    controller_b: Optional[str] = None


@dataclass
class ExportConfig:
    out: Optional[str] = None  # python -m bookrl.export export.out=DIR
    force: bool = False  # export into a non-empty DIR or over a shipped export (policies/NAME/)


@dataclass
class BookRLConfig:
    robot: RobotConfig = field(default_factory=RobotConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    nominal: NominalConfig = field(default_factory=NominalConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    bench: BenchConfig = field(default_factory=BenchConfig)
    rollout: Optional[RolloutConfig] = None  # +rollout=default (bookrl.rollout adds it)
    protocol: Optional[ProtocolConfig] = None  # +protocol=NAME
    export: ExportConfig = field(default_factory=ExportConfig)
    seed: int = MISSING
    checkpoint: Optional[str] = None
    resume: Optional[str] = None
    init_from: Optional[str] = None
    transfer: List[str] = field(default_factory=list)  # bound keys a policy may run with other values of (bookrl.binding)


def register() -> None:
    ConfigStore.instance().store(name=SCHEMA_NAME, node=BookRLConfig)


register()


# ------------------------------------------------------------------ validation


def _fail(key: str, value, allowed: str):
    raise BookRLError(f"{key}={_show(value)} not allowed; {allowed}")


def _show(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return f"{value:g}"
    return str(value)


class _Checker:
    """Range checks on a plain (resolved) config dict; keys are written as dotted paths."""

    def __init__(self, data: dict):
        self.data = data

    def get(self, key: str):
        node = self.data
        for part in key.split("."):
            node = node[part]
        return node

    def number(self, key, lo=None, hi=None, lo_open=False, hi_open=False, what=None):
        v = self.get(key)
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if ok and lo is not None:
            ok = v > lo if lo_open else v >= lo
        if ok and hi is not None:
            ok = v < hi if hi_open else v <= hi
        if not ok:
            _fail(key, v, what or _range_text(lo, hi, lo_open, hi_open))
        return v

    def positive(self, key, what=None):
        return self.number(key, 0, lo_open=True, what=what or "must be > 0")

    def nonneg(self, key, what=None):
        return self.number(key, 0, what=what or "must be >= 0")

    def fraction(self, key):
        return self.number(key, 0, 1, what="must be a fraction in [0, 1]")

    def count(self, key, minimum=1):
        return self.number(key, minimum, what=f"must be an integer >= {minimum}")

    def choice(self, key, allowed):
        v = self.get(key)
        if v not in allowed:
            _fail(key, v, "allowed: " + ", ".join(str(a) for a in allowed))
        return v

    def pair(self, key, positive=True):
        v = self.get(key)
        ok = (
            isinstance(v, list)
            and len(v) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
        )
        ok = ok and v[0] <= v[1] and (v[0] >= 0 if positive else True)
        if not ok:
            _fail(key, v, "must be a range [low, high] with 0 <= low <= high")
        return v

    def vector(self, key, length, positive=False):
        v = self.get(key)
        ok = (
            isinstance(v, list)
            and len(v) == length
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
        )
        if ok and positive:
            ok = all(x > 0 for x in v)
        if not ok:
            _fail(key, v, f"must be a list of {length} finite{' positive' if positive else ''} numbers")
        return v


def _range_text(lo, hi, lo_open, hi_open) -> str:
    if lo is not None and hi is not None:
        return f"allowed: {lo} {'<' if lo_open else '<='} value {'<' if hi_open else '<='} {hi}"
    if lo is not None:
        return f"must be {'>' if lo_open else '>='} {lo}"
    if hi is not None:
        return f"must be {'<' if hi_open else '<='} {hi}"
    return "must be a finite number"


def validate(cfg, explicit: set[str] | None = None, frozen_bank: bool = True) -> None:
    """All range checks of a composed config, before any scene is built. Raises BookRLError (one line).

    explicit: dotted keys the user set on the command line (a frozen bank's fixed conditions may not
    be set to other values; without it, a value differing from conf/env/default.yaml counts as set).
    frozen_bank: the command evaluates on eval.bank / the protocol's banks (evaluate, rollout,
    protocol); train and bench sample their conditions from env.* and skip that check.
    """
    from bookrl import banks

    missing = sorted(OmegaConf.missing_keys(cfg)) if OmegaConf.is_config(cfg) else []
    if missing:
        raise BookRLError(f"{missing[0]} has no value (???); set it in conf/ or on the command line")
    try:
        data = OmegaConf.to_container(cfg, resolve=True) if OmegaConf.is_config(cfg) else dict(cfg)
    except Exception as err:  # an interpolation that does not resolve, or resolves to a wrong type
        raise BookRLError(f"config does not resolve: {one_line(err)}") from None
    c = _Checker(data)
    _check_unknown_keys(data)
    c.number("seed", 0, SEED_MAX, hi_open=True, what=f"seeds are integers in [0, 2^32) = [0, {SEED_MAX - 1}]")
    for key in ("checkpoint", "resume", "init_from"):
        v = data.get(key)
        if v is not None and not str(v).strip():
            _fail(key, v, "must be a path to a checkpoint file (or null)")
    _check_env(c)
    c.choice("controller.mode", ("nominal", "residual", "ppo_only"))
    _check_nominal(c)
    bank_names = tuple(banks.RECIPES)
    _check_eval(c, bank_names)
    _check_train(c, bank_names)
    c.choice("logger.backend", ("csv", "tensorboard", "wandb"))
    c.count("bench.warmup_steps", 0)
    c.count("bench.steps", 1)
    c.count("bench.repeats", 1)
    c.choice("bench.mode", ("env", "train"))
    c.count("bench.dynamic_steps", 0)
    c.count("bench.train_batches", 1)
    if data.get("rollout") is not None:
        _check_rollout(c)
    if data.get("protocol") is not None:
        _check_protocol(c, bank_names)
    if frozen_bank:
        check_frozen_bank(cfg, data, explicit)


def _check_unknown_keys(data: dict) -> None:
    """Keys added with +key=value that the schema does not know (Hydra lets `+` add them)."""
    schema = OmegaConf.to_container(OmegaConf.structured(BookRLConfig), throw_on_missing=False)

    def walk(d, s, prefix):
        for k, v in d.items():
            key = f"{prefix}{k}"
            if k not in s:
                raise BookRLError(unknown_key_message(key))
            if isinstance(v, dict) and isinstance(s[k], dict) and key not in _FREE_DICTS:
                walk(v, s[k], key + ".")

    walk(data, schema, "")


# Nodes whose keys are free (a Dict[str, ...] in the schema) or filled by optional groups.
_FREE_DICTS = ("env.contact.engine", "rollout", "protocol", "hydra")


def unknown_key_message(full_key: str) -> str:
    """'unknown key ...' with the closest known key, or the keys of its parent node."""
    import difflib

    parent, _, leaf = full_key.rpartition(".")
    node = OmegaConf.to_container(OmegaConf.structured(BookRLConfig), throw_on_missing=False)
    try:
        for part in parent.split(".") if parent else []:
            node = node[part]
        known = [str(k) for k in node] if isinstance(node, dict) else []
    except (KeyError, TypeError):
        known = []
    near = difflib.get_close_matches(leaf, known, n=1)
    where = f"{parent}." if parent else ""
    if near:
        return f"unknown key '{full_key}'; did you mean '{where}{near[0]}'?"
    return f"unknown key '{full_key}'" + (f"; keys of {parent or 'the config'}: {', '.join(known)}" if known else "")


def _check_env(c: _Checker) -> None:
    for check in (_check_env_rates, _check_env_book_shelf, _check_env_grasp_control, _check_env_contact, _check_env_outcome):
        check(c, "env.")


def _check_env_rates(c: _Checker, e: str) -> None:
    c.count(e + "num_envs", 1)
    c.count(e + "num_workers", 0)
    phys = c.count(e + "physics_hz", 1)
    ctrl = c.count(e + "control_hz", 1)
    if phys % ctrl:
        raise BookRLError(
            f"env.control_hz={ctrl} not allowed with env.physics_hz={phys}: the physics rate must be "
            f"a whole multiple of the control rate (divisors of {phys}: "
            f"{', '.join(str(d) for d in range(1, phys + 1) if phys % d == 0)})"
        )
    ep = c.positive(e + "episode_s", what="must be > 0 (seconds per episode)")
    if round(ep * ctrl) < 1:
        _fail(e + "episode_s", ep, f"an episode must last at least one control step (1/{ctrl} s)")
    c.number(e + "clearance_mm", 0, 30, lo_open=True, what="allowed: 0 < clearance_mm <= 30")
    c.number(e + "perturbation_scale", 0, 3, what="allowed: 0 <= perturbation_scale <= 3")
    c.choice(e + "curriculum_stage", ("narrow", "broad"))
    c.choice(e + "neighbours", ("static", "dynamic"))
    c.count(e + "solver_iterations", 1)


def _check_env_book_shelf(c: _Checker, e: str) -> None:
    for k in ("depth_m", "height_m", "thickness_m", "mass_kg"):
        c.positive(f"{e}book.{k}")
    for k in ("lateral_friction", "spinning_friction"):
        c.nonneg(f"{e}book.{k}")
    for k in ("depth_m", "height_m", "thickness_m", "density_kg_m3", "lateral_friction"):
        c.pair(f"{e}book.ranges.{k}")
    if c.get(f"{e}book.max_hold_torque_per_mu_nm") is not None:
        c.positive(f"{e}book.max_hold_torque_per_mu_nm")
    s = e + "shelf."
    for k in (
        "slot_depth_m",
        "neighbour_mass_kg",
        "board_width_m",
        "base_board_thickness_m",
        "back_board_thickness_m",
        "back_board_height_m",
        "wall_thickness_m",
        "wall_height_m",
    ):
        c.positive(s + k)
    c.count(s + "num_locations", 1)
    if c.get(s + "movable_per_side") is not None:
        c.count(s + "movable_per_side", 1)
    for k in ("lateral_friction", "wall_gap_m", "spine_radius_m", "base_board_overhang_m"):
        c.nonneg(s + k)
    for k in ("mouth_x_m", "board_top_z_m"):
        c.number(s + k)
    board_bottom = c.get(s + "board_top_z_m") - c.get(s + "base_board_thickness_m")
    c.number(
        s + "floor_z_m", hi=board_bottom, hi_open=True, what=f"must be below the base board's bottom (z = {board_bottom:g} m)"
    )
    for k in ("neighbour_thickness_m", "neighbour_height_m", "neighbour_recess_m", "other_gap_m"):
        c.pair(s + k)


def _check_env_grasp_control(c: _Checker, e: str) -> None:
    for k in ("rear_face_behind_tcp_m", "finger_lateral_friction", "finger_spinning_friction", "hover_m", "settle_s"):
        c.nonneg(f"{e}grasp.{k}")
    c.positive(e + "grasp.finger_coupling_max_force_n")
    c.fraction(e + "grasp.finger_coupling_erp")
    c.positive(e + "grasp.finger_position_gain")
    c.nonneg(e + "start.standoff_m")
    for k in PerturbationConfig.__dataclass_fields__:
        c.nonneg(f"{e}perturbation.{k}")
    c.fraction(e + "narrow_factor")
    book_pose_mode(c.get(e + "observation.book_pose"))  # one line naming the value and the allowed ones
    k = e + "control."
    c.vector(k + "unit_m", 3, positive=True)
    c.vector(k + "unit_deg", 2, positive=True)
    for name in ("max_lead_m", "max_lead_deg", "position_gain"):
        c.positive(k + name)
    c.nonneg(k + "ik_damping")
    c.nonneg(k + "start_ik_damping")
    for name in ("open_s", "retreat_s", "close_s", "retreat_m"):
        c.nonneg(f"{k}release.{name}")
    if c.get(k + "drive.wrench_limit") is not None:
        c.vector(k + "drive.wrench_limit", 6, positive=True)
    c.nonneg(k + "drive.torque_floor_nm")
    for name in ("window_s", "min_push_m"):
        c.positive(f"{k}stuck_release.{name}")
    c.number(k + "stuck_release.progress_ratio", lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    c.nonneg(k + "stuck_release.min_depth_m")
    c.nonneg(k + "release_ceiling.margin_m")


def _check_env_contact(c: _Checker, e: str) -> None:
    for name in ("erp", "contact_erp"):
        if c.get(f"{e}contact.{name}") is not None:
            c.fraction(f"{e}contact.{name}")
    for name in ("solver_residual_threshold", "book_stiffness", "book_damping"):
        if c.get(f"{e}contact.{name}") is not None:
            c.nonneg(f"{e}contact.{name}")
    c.choice(e + "contact.book_shape", ("box", "hull"))
    c.choice(e + "contact.box_contacts", ("box", "sat_hull"))
    c.positive(e + "contact.book_margin_m")
    for key in ("contact.book", "grasp.pad"):
        stiff, damp = c.get(f"{e}{key}_stiffness"), c.get(f"{e}{key}_damping")
        if (stiff is None) != (damp is None):
            raise BookRLError(
                f"{e}{key}_stiffness={_show(stiff)} with {e}{key}_damping={_show(damp)} not allowed; "
                "set both (a contact spring, N/m and N s/m) or neither"
            )
        if stiff is not None:
            c.positive(f"{e}{key}_stiffness")
            c.positive(f"{e}{key}_damping")


def _check_env_outcome(c: _Checker, e: str) -> None:
    for name in FaultConfig.__dataclass_fields__:
        if name == "topple_upright_max_dot":
            c.number(e + "fault.topple_upright_max_dot", -1, 1, what="allowed: -1 <= topple_upright_max_dot <= 1 (a cosine)")
        else:
            c.positive(f"{e}fault.{name}")
    c.number(e + "disturbance.topple_tilt_deg", 0, 90, lo_open=True, what="allowed: 0 < topple_tilt_deg <= 90 (degrees)")
    if c.get(e + "disturbance.max_displacement_mm") is not None:
        c.positive(e + "disturbance.max_displacement_mm", what="must be > 0 (mm), or null for no limit")
    c.positive(e + "seat_depth_m")
    for name in SuccessConfig.__dataclass_fields__:
        if name == "hold_updates":
            c.count(e + "success.hold_updates", 1)
        elif name == "upright_min_dot":
            c.number(e + "success.upright_min_dot", -1, 1, what="allowed: -1 <= upright_min_dot <= 1 (a cosine)")
        elif name == "max_overlap_mm":
            if c.get(e + "success.max_overlap_mm") is not None:
                c.positive(e + "success.max_overlap_mm", what="must be > 0 (mm), or null for the paper's verdict alone")
                if not c.get(e + "contact.metrics"):
                    raise BookRLError(
                        f"{e}success.max_overlap_mm={_show(c.get(e + 'success.max_overlap_mm'))} with "
                        f"{e}contact.metrics=false not allowed; the bound needs the contact measurement "
                        "(set contact.metrics=true, or max_overlap_mm=null for the paper's verdict alone)"
                    )
        else:
            c.positive(f"{e}success.{name}")
    for name in RewardConfig.__dataclass_fields__:
        c.nonneg(f"{e}reward.{name}")


def _check_nominal(c: _Checker) -> None:
    c.fraction("nominal.gain")
    for k in ("gate_lateral_m", "gate_vertical_m", "gate_yaw_deg", "gate_pitch_deg", "forward_max", "release_depth_m"):
        c.positive(f"nominal.{k}")
    for k in ("forward_min", "push_forward"):
        c.nonneg(f"nominal.{k}")


def _bank_size(name: str) -> int:
    from bookrl import banks

    return int(banks.RECIPES[name]["n"])


def _check_eval(c: _Checker, bank_names) -> None:
    bank = c.get("eval.bank")
    if bank not in bank_names + ("sampled",):
        raise BookRLError(
            f"eval.bank={_show(bank)}: bank '{bank}' not found; available: {', '.join(bank_names)}, "
            "or sampled (a fresh draw from seed + env.*)"
        )
    n = c.get("eval.n")
    if n is not None:
        c.count("eval.n", 1)
        if bank != "sampled" and n > _bank_size(bank):
            _fail("eval.n", n, f"bank '{bank}' has {_bank_size(bank)} conditions")
    c.choice("eval.policy", ("checkpoint", "zero", "random"))
    c.choice("eval.release_action", ("deterministic", "sampled"))


def _check_train(c: _Checker, bank_names) -> None:
    t = "train."
    num_envs = c.count(t + "num_envs", 1)
    steps = c.count(t + "rollout_steps", 1)
    fpb = c.count(t + "frames_per_batch", 1)
    if fpb % num_envs:
        raise BookRLError(f"train.frames_per_batch={fpb} must be a multiple of train.num_envs={num_envs}")
    total = c.count(t + "total_frames", 1)
    if total < fpb:
        _fail(t + "total_frames", total, f"must be at least one batch (train.frames_per_batch = {num_envs} x {steps} = {fpb})")
    c.count(t + "epochs", 1)
    c.count(t + "minibatch_size", 1)
    c.positive(t + "lr")
    c.positive(t + "adam_eps")
    c.fraction(t + "gamma")
    c.fraction(t + "gae_lambda")
    c.positive(t + "clip_epsilon")
    c.nonneg(t + "entropy_coeff")
    c.nonneg(t + "critic_coeff")
    c.choice(t + "loss_critic_type", ("l1", "l2", "smooth_l1"))
    c.positive(t + "max_grad_norm")
    hidden = c.get(t + "hidden")
    if not (isinstance(hidden, list) and hidden and all(isinstance(h, int) and h > 0 for h in hidden)):
        _fail(t + "hidden", hidden, "must be a non-empty list of positive layer widths, e.g. [256,256]")
    c.positive(t + "init_std")
    c.positive(t + "init_std_release")
    c.nonneg(t + "last_layer_gain")
    c.positive(t + "obs_clip")
    c.fraction(t + "curriculum.switch_frac")
    c.count(t + "trailing_frames", 1)
    c.count(t + "log_every_batches", 1)
    c.count(t + "checkpoint_every_frames", 1)
    c.count(t + "eval_every_frames", 0)
    bank = c.get(t + "eval_bank")
    if bank not in bank_names:
        raise BookRLError(f"train.eval_bank={_show(bank)}: bank '{bank}' not found; available: {', '.join(bank_names)}")
    n = c.count(t + "eval_n", 0)
    if n > _bank_size(bank):
        _fail(t + "eval_n", n, f"bank '{bank}' has {_bank_size(bank)} conditions")
    c.count(t + "torch_threads", 1)
    c.choice(t + "precision", UPDATE_PRECISIONS)


def _check_rollout(c: _Checker) -> None:
    r = "rollout."
    c.choice(r + "format", ("mp4", "gif"))
    for k in ("every", "width", "height"):
        c.count(r + k, 1)
    c.count(r + "num_keyframes", 2)
    c.nonneg(r + "hold_s")
    ids = c.get(r + "ids")
    ids_list = ids if isinstance(ids, list) else [ids]
    if not ids_list or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in ids_list):
        _fail(r + "ids", ids, "must be a non-empty list of condition ids (integers >= 0)")
    for k in ("distance",):
        c.positive(f"{r}camera.{k}")


def _check_protocol(c: _Checker, bank_names) -> None:
    p = c.get("protocol")
    if p.get("n") is not None:
        c.count("protocol.n", 1)
    for key in ("residual", "ppo_only"):
        v = p.get(key)
        if not (v is None or isinstance(v, str) or (isinstance(v, list) and all(isinstance(x, str) for x in v))):
            _fail(f"protocol.{key}", v, "must be a list of checkpoint paths, e.g. [r0.pt,r1.pt]")
    for i, pt in enumerate(p.get("points") or []):
        if pt.get("bank") not in bank_names:
            raise BookRLError(
                f"protocol.points[{i}].bank={_show(pt.get('bank'))}: bank '{pt.get('bank')}' not found; "
                f"available: {', '.join(bank_names)}"
            )
        if p.get("n") is not None and p["n"] > _bank_size(pt["bank"]):
            _fail("protocol.n", p["n"], f"bank '{pt['bank']}' has {_bank_size(pt['bank'])} conditions")
    if p.get("seed") is not None:
        c.number("protocol.seed", 0, SEED_MAX, hi_open=True, what="seeds are integers in [0, 2^32)")
    for k in ("lateral_mm", "yaw_deg"):
        if p.get(k) is not None:
            c.nonneg(f"protocol.{k}")
    if p.get("slot_error") is not None:
        c.choice("protocol.slot_error", PAIRED_SLOT_ERRORS)


# ------------------------------------------------------------------ frozen banks fix their conditions

# The recipe's own keys (env key -> recipe key, the value the env key would have without a recipe).
_RECIPE_KEYS = {
    "clearance_mm": "clearance_mm",
    "perturbation_scale": "perturbation_scale",
    "book.randomize": "book_random",
    "book.max_hold_torque_per_mu_nm": "book_hold_limit_nm",
}
# Everything else a bank's rows are drawn from (bookrl.scenario.sample_row): the bank was drawn with the
# values of conf/env/default.yaml, so another value here would be ignored by the frozen rows.
_DRAWN_FROM = (
    "perturbation",
    "book.ranges",
    "book.depth_m",
    "book.thickness_m",
    "book.height_m",
    "book.mass_kg",
    "book.lateral_friction",
    "shelf.num_locations",
    "shelf.neighbour_thickness_m",
    "shelf.neighbour_height_m",
    "shelf.neighbour_recess_m",
    "shelf.other_gap_m",
)


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def _default_env() -> dict:
    from bookrl.robot import REPO_ROOT

    return OmegaConf.to_container(OmegaConf.load(REPO_ROOT / "conf" / "env" / "default.yaml"), resolve=True)


def frozen_banks_of(data: dict) -> list[tuple[str, str]]:
    """(config key, bank name) of the frozen banks this config evaluates on."""
    out = []
    if data.get("protocol") is not None:
        if data["protocol"].get("points"):
            out += [(f"protocol.points[{i}].bank", pt["bank"]) for i, pt in enumerate(data["protocol"]["points"])]
        return out  # protocols choose their banks; eval.bank is not used
    if data["eval"]["bank"] != "sampled":
        out.append(("eval.bank", data["eval"]["bank"]))
    return out


def check_frozen_bank(cfg, data: dict, explicit: set[str] | None = None) -> None:
    """A frozen bank fixes clearance, perturbation scale, book randomisation and every drawn range:
    setting one of them to another value would be silently ignored, so it is an error."""
    from bookrl import banks

    used = frozen_banks_of(data)
    if not used:
        return
    default = _flat(_default_env())
    env = _flat(data["env"])
    explicit = {k[4:] for k in (explicit or ()) if k.startswith("env.")}

    def set_by_user(key):
        return key in explicit or (key in default and env.get(key) != default[key])

    points = data["protocol"]["points"] if data.get("protocol") is not None else None
    for where, name in used:
        recipe = banks.RECIPES[name]
        for key, rkey in _RECIPE_KEYS.items():
            fixed = recipe.get(rkey, False if rkey == "book_random" else None)
            if set_by_user(key) and env[key] != fixed:
                hint = _sweep_hint(key, env[key], points)
                raise BookRLError(
                    f"env.{key}={_show(env[key])} conflicts with frozen bank '{name}' ({where}), "
                    f"which fixes {rkey}={_show(fixed)}; {hint}"
                )
        for key in env:
            drawn = any(key == d or key.startswith(d + ".") for d in _DRAWN_FROM)
            if drawn and key in default and env[key] != default[key]:
                raise BookRLError(
                    f"env.{key}={_show(env[key])} conflicts with frozen bank '{name}' ({where}), "
                    f"drawn with env.{key}={_show(default[key])} (conf/env/default.yaml); "
                    f"use eval.bank=sampled to draw conditions from other ranges"
                )


def _sweep_hint(key: str, value, points) -> str:
    from bookrl import banks

    rkey = _RECIPE_KEYS[key]
    match = [
        n
        for n, r in banks.RECIPES.items()
        if r.get(rkey, False) == value
        and all(
            r.get(k2, False) == banks.RECIPES["controller_3mm"].get(k2, False)
            for k2 in ("clearance_mm", "perturbation_scale", "book_random")
            if k2 != rkey
        )
    ]
    if points is not None:
        return "protocols evaluate each point on its own bank; drop the override"
    if match:
        return f"use eval.bank={match[0]} (the bank with that value) or eval.bank=sampled"
    return "use eval.bank=sampled to draw conditions with that value"


def one_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__
