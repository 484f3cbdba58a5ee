"""The env group's typed nodes (conf/env/*.yaml): every env.* setting declared once, with its range, and the rules
that tie two settings together.

Where a task module owns a node, the node is that module's own dataclass (env.success: SuccessThresholds,
env.fault: FaultThresholds, env.disturbance: DisturbanceThresholds, env.control.stuck_release: StuckRelease); the
rest are declared here. Fields are declared with bookrl.config_fields (MISSING: every env option sets the key; a
default marks a key some option, or a config written before it existed, leaves out). bookrl.config_schema walks
these nodes and then runs ENV_RULES, the checks no single field can make.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from bookrl.config_fields import (
    MISSING,
    POSITIVE,
    Number,
    choice,
    count,
    fail,
    finite,
    fraction,
    nonneg,
    number,
    pair,
    positive,
    setting,
    show,
    vector,
)
from bookrl.control.fusion import MAX_UNIT_DEG, MAX_UNIT_M
from bookrl.control.stuck import StuckRelease
from bookrl.errors import BookRLError
from bookrl.scenario import STAGES
from bookrl.shelf import NEIGHBOUR_MODES
from bookrl.task.book_pose import book_pose_mode
from bookrl.task.disturbance import DisturbanceThresholds
from bookrl.task.success import SuccessThresholds
from bookrl.task.terminations import FaultThresholds

# env.contact: the book's collision shape (bookrl.sim.book_body) and how box-box contacts are made (bookrl.sim.bodies);
# declared with the node, as the simulator modules that act on them load PyBullet when imported
BOOK_SHAPES = ("box", "hull")
BOX_CONTACTS = ("box", "sat_hull")


@dataclass
class BookRangesConfig:
    depth_m: List[float] = pair(positive=True)  # a drawn book has a size and a mass
    height_m: List[float] = pair(positive=True)
    thickness_m: List[float] = pair(positive=True)
    density_kg_m3: List[float] = pair(positive=True)
    lateral_friction: List[float] = pair()


@dataclass
class BookConfig:
    depth_m: float = positive()
    height_m: float = positive()
    thickness_m: float = positive()
    mass_kg: float = positive()
    lateral_friction: float = nonneg()
    spinning_friction: float = nonneg()
    randomize: bool = MISSING
    max_hold_torque_per_mu_nm: Optional[float] = positive(default=None)
    ranges: BookRangesConfig = field(default_factory=BookRangesConfig)


@dataclass
class ShelfConfig:
    slot_depth_m: float = positive()
    mouth_x_m: float = finite()
    board_top_z_m: float = finite()
    num_locations: int = count(1)
    lateral_friction: float = nonneg()
    neighbour_thickness_m: List[float] = pair(positive=True)
    neighbour_height_m: List[float] = pair(positive=True)
    neighbour_recess_m: List[float] = pair()
    other_gap_m: List[float] = pair()
    neighbour_mass_kg: float = positive()
    movable_per_side: Optional[int] = count(1, default=None)
    wall_gap_m: float = nonneg()
    spine_radius_m: float = nonneg()
    board_width_m: float = positive()
    base_board_thickness_m: float = positive()
    base_board_overhang_m: float = nonneg()
    back_board_thickness_m: float = positive()
    back_board_height_m: float = positive()
    wall_thickness_m: float = positive()
    wall_height_m: float = positive()
    floor_z_m: float = MISSING  # below the base board (shelf_floor)


@dataclass
class GraspConfig:
    rear_face_behind_tcp_m: float = nonneg()
    finger_lateral_friction: float = nonneg()
    finger_spinning_friction: float = nonneg()
    hover_m: float = nonneg()
    finger_coupling_max_force_n: float = positive()
    finger_coupling_erp: float = fraction()
    finger_position_gain: float = positive()
    pad_stiffness: Optional[float] = None  # with pad_damping, or neither (contact_springs)
    pad_damping: Optional[float] = None
    settle_s: float = nonneg(default=0.0)


@dataclass
class StartConfig:
    standoff_m: float = nonneg()


@dataclass
class PerturbationConfig:
    depth_m: float = nonneg()
    lateral_m: float = nonneg()
    vertical_m: float = nonneg()
    yaw_deg: float = nonneg()
    pitch_deg: float = nonneg()
    roll_deg: float = nonneg()
    grasp_depth_m: float = nonneg()
    grasp_vertical_m: float = nonneg()
    grasp_pitch_deg: float = nonneg()
    joint_rad: float = nonneg()
    slot_lateral_m: float = nonneg()
    slot_yaw_deg: float = nonneg()


@dataclass
class ObservationConfig:
    # true | from_tcp (a boolean or a string); the message names the value and the allowed ones
    book_pose: Any = setting(lambda key, value: book_pose_mode(value, key))


@dataclass
class ReleaseConfig:
    open_s: float = nonneg()
    retreat_s: float = nonneg()
    retreat_m: float = nonneg()
    close_s: float = nonneg()


@dataclass
class DriveConfig:
    """The arm's position servo (conf/env/default.yaml; bookrl.control.drive)."""

    gravity_compensation: bool = MISSING
    # 6 values: force (N) x, y, z, torque (N m) x, y, z
    wrench_limit: Optional[List[float]] = vector(6, positive=True, default=None)
    torque_floor_nm: float = nonneg()
    substep_ramp: bool = False  # the servo target ramps over the substeps (configs written before it: jumps)


@dataclass
class ReleaseCeilingConfig:
    enabled: bool = False  # configs written before it: no ceiling
    margin_m: float = nonneg(default=0.010)


@dataclass
class ControlConfig:
    unit_m: List[float] = vector(3, True, hi=MAX_UNIT_M, what=f"must be 3 per-step limits x, y, z in (0, {MAX_UNIT_M:g}] m")
    unit_deg: List[float] = vector(
        2, True, hi=MAX_UNIT_DEG, what=f"must be 2 per-step limits yaw, pitch in (0, {MAX_UNIT_DEG:g}] deg"
    )
    max_lead_m: float = number(0, MAX_UNIT_M, lo_open=True)
    max_lead_deg: float = number(0, MAX_UNIT_DEG, lo_open=True)
    ik_damping: float = nonneg()
    start_ik_damping: float = nonneg()
    position_gain: float = positive()
    forward_gate: bool = MISSING
    release_floor: bool = MISSING
    stuck_release: StuckRelease = field(default_factory=StuckRelease)
    release_ceiling: ReleaseCeilingConfig = field(default_factory=ReleaseCeilingConfig)
    release_at_rest: bool = False  # configs written before it: the release starts from the push's lead
    release: ReleaseConfig = field(default_factory=ReleaseConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)


@dataclass
class ContactConfig:
    """Contact model and its measurement (values in conf/env/default.yaml; experiments/contact_fidelity/notes.md)."""

    metrics: bool = MISSING
    erp: float = fraction()
    contact_erp: float = fraction()
    solver_residual_threshold: float = nonneg()
    engine: Dict[str, Any] = field(default_factory=dict)  # extra setPhysicsEngineParameter keywords
    static_maximal: bool = MISSING
    dynamic_maximal: bool = MISSING
    book_shape: str = choice(BOOK_SHAPES)
    book_margin_m: float = positive()
    box_contacts: str = choice(BOX_CONTACTS)
    book_stiffness: Optional[float] = nonneg(default=None)  # with book_damping, or neither (contact_springs)
    book_damping: Optional[float] = nonneg(default=None)


@dataclass
class RewardConfig:
    progress_per_mm: float = nonneg()
    lateral_per_mm: float = nonneg()
    lateral_post_per_mm: float = nonneg()
    vertical_per_mm: float = nonneg()
    yaw_per_deg: float = nonneg()
    success_bonus: float = nonneg()
    drop_penalty: float = nonneg()
    action_l2: float = nonneg()
    slip_per_mm: float = nonneg()
    overlap_per_mm: float = nonneg()


@dataclass
class EnvConfig:
    num_envs: int = count(1)
    num_workers: int = count(0)
    physics_hz: int = count(1)
    control_hz: int = count(1)  # the physics rate a whole multiple of it (rates)
    episode_s: float = positive("must be > 0 (seconds per episode)")
    clearance_mm: float = number(0, 30, lo_open=True, what="allowed: 0 < clearance_mm <= 30")
    perturbation_scale: float = number(0, 3, what="allowed: 0 <= perturbation_scale <= 3")
    curriculum_stage: str = choice(STAGES)
    neighbours: str = choice(NEIGHBOUR_MODES)
    visuals: bool = MISSING
    solver_iterations: int = count(1)
    book: BookConfig = field(default_factory=BookConfig)
    shelf: ShelfConfig = field(default_factory=ShelfConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    start: StartConfig = field(default_factory=StartConfig)
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    narrow_factor: float = fraction()
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    fault: FaultThresholds = field(default_factory=FaultThresholds)
    disturbance: DisturbanceThresholds = field(default_factory=DisturbanceThresholds)
    seat_depth_m: float = positive()
    success: SuccessThresholds = field(default_factory=SuccessThresholds)
    reward: RewardConfig = field(default_factory=RewardConfig)


# ------------------------------------------------------------------ rules between settings (after the fields' own)


def rates(data: dict) -> None:
    """The physics rate a whole multiple of the control rate; an episode at least one control step long."""
    env = data["env"]
    phys, ctrl = env["physics_hz"], env["control_hz"]
    if phys % ctrl:
        raise BookRLError(
            f"env.control_hz={ctrl} not allowed with env.physics_hz={phys}: the physics rate must be "
            f"a whole multiple of the control rate (divisors of {phys}: "
            f"{', '.join(str(d) for d in range(1, phys + 1) if phys % d == 0)})"
        )
    if round(env["episode_s"] * ctrl) < 1:
        fail("env.episode_s", env["episode_s"], f"an episode must last at least one control step (1/{ctrl} s)")


def shelf_floor(data: dict) -> None:
    """The floor below the base board's bottom face."""
    s = data["env"]["shelf"]
    board_bottom = s["board_top_z_m"] - s["base_board_thickness_m"]
    what = f"must be below the base board's bottom (z = {board_bottom:g} m)"
    Number(hi=board_bottom, hi_open=True, what=what)("env.shelf.floor_z_m", s["floor_z_m"])


def contact_springs(data: dict) -> None:
    """A contact spring (the book's, the finger pads'): stiffness and damping both set (both > 0), or neither."""
    for node, key in (("contact", "book"), ("grasp", "pad")):
        stiff, damp = data["env"][node][f"{key}_stiffness"], data["env"][node][f"{key}_damping"]
        name = f"env.{node}.{key}"
        if (stiff is None) != (damp is None):
            raise BookRLError(
                f"{name}_stiffness={show(stiff)} with {name}_damping={show(damp)} not allowed; "
                "set both (a contact spring, N/m and N s/m) or neither"
            )
        if stiff is not None:
            POSITIVE(f"{name}_stiffness", stiff)
            POSITIVE(f"{name}_damping", damp)


def overlap_needs_metrics(data: dict) -> None:
    """env.success.max_overlap_mm bounds the measured overlap: it needs env.contact.metrics."""
    bound = data["env"]["success"]["max_overlap_mm"]
    if bound is not None and not data["env"]["contact"]["metrics"]:
        raise BookRLError(
            f"env.success.max_overlap_mm={show(bound)} with env.contact.metrics=false not allowed; the bound needs "
            "the contact measurement (set contact.metrics=true, or max_overlap_mm=null for the paper's verdict alone)"
        )


ENV_RULES = (rates, shelf_floor, contact_springs, overlap_needs_metrics)
