"""The typed nodes of the groups the commands read: controller, eval, train, logger, bench, rollout, protocol, export.

Each setting is declared once, with its range (bookrl.config_fields; MISSING: every option of the group sets the
key). Allowed values come from the module that acts on them (controller modes: bookrl.control.fusion; logger
backends: bookrl.loggers; video formats: bookrl.video.writers; the paired protocol's slot errors: bookrl.scenario).
Those whose module loads torch or the simulator when imported, or is a command, are declared here instead, so that
composing a configuration loads neither: the episode runner's policies and release actions (bookrl.episodes imports
them from here), TorchRL's critic losses, the PPO update's precisions, training's learners, the bench modes. Bank
names and sizes are bookrl.bank_checks'.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from bookrl.collectors import COLLECTOR_BACKENDS, check_collector
from bookrl.config_fields import (
    MISSING,
    SEED_MAX,
    choice,
    count,
    fail,
    fraction,
    nonneg,
    number,
    positive,
    setting,
)
from bookrl.control.fusion import MODES
from bookrl.errors import BookRLError
from bookrl.loggers import LOGGER_BACKENDS
from bookrl.scenario import PAIRED_SLOT_ERRORS
from bookrl.video.writers import VIDEO_FORMATS

EVAL_POLICIES = ("checkpoint", "zero", "random")  # eval.policy (bookrl.episodes.controller_actor)
RELEASE_ACTIONS = ("deterministic", "sampled")  # eval.release_action (bookrl.episodes.ReleaseNoise)
LOSS_CRITIC_TYPES = ("l1", "l2", "smooth_l1")  # train.loss_critic_type (TorchRL's ClipPPOLoss)
UPDATE_PRECISIONS = ("auto", "fp32", "bf16")  # train.precision (bookrl.ppo.update_dtype)
BENCH_MODES = ("env", "train")  # bench.mode (bookrl.bench)
LEARNERS = ("torchrl", "sb3")  # train.learner: TorchRL's PPO | Stable-Baselines3's (bookrl.learners picks)
OBS_STATS_DTYPES = ("float32", "float64")  # train.obs_stats_dtype (bookrl.policy.obs_normaliser)


def layer_widths(key: str, v) -> None:
    if not (isinstance(v, list) and v and all(isinstance(h, int) and h > 0 for h in v)):
        fail(key, v, "must be a non-empty list of positive layer widths, e.g. [256,256]")


def condition_ids(key: str, v) -> None:
    ids = v if isinstance(v, list) else [v]
    if not ids or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in ids):
        fail(key, v, "must be a non-empty list of condition ids (integers >= 0)")


def checkpoint_paths(key: str, v) -> None:
    if not (v is None or isinstance(v, str) or (isinstance(v, list) and all(isinstance(x, str) for x in v))):
        fail(key, v, "must be a list of checkpoint paths, e.g. [r0.pt,r1.pt]")


@dataclass
class ControllerConfig:
    mode: str = choice(MODES)


@dataclass
class EvalConfig:
    bank: str = MISSING  # a frozen bank, or sampled (bookrl.bank_checks)
    n: Optional[int] = count(1)  # null: the whole bank
    policy: str = choice(EVAL_POLICIES)
    release_action: str = choice(RELEASE_ACTIONS)
    progress: bool = MISSING


@dataclass
class CurriculumConfig:
    switch_frac: float = fraction()


@dataclass
class SB3Config:
    """train.learner=sb3's own settings (the PPO ones are train.*'s)."""

    squash: bool = MISSING  # false: SB3's diagonal Gaussian, actions clipped to [-1, 1]; true: tanh-squashed


@dataclass
class CollectorConfig:
    """Where training's transitions are collected (bookrl.collectors; docs/cluster.md)."""

    backend: str = choice(COLLECTOR_BACKENDS)
    num_collectors: int = count(1)  # collector processes (multiprocess, ray), train.num_envs / num_collectors scenes each
    ray_address: Optional[str] = None  # ray: null = a local cluster started for the run; "auto" | "HOST:PORT" = join one
    cpus_per_collector: float = positive()  # ray: the CPUs each collector actor requests from the cluster


@dataclass
class TrainConfig:
    num_envs: int = count(1)
    rollout_steps: int = count(1)
    frames_per_batch: int = count(1)  # a multiple of num_envs (batch)
    total_frames: int = count(1)  # at least one batch (batch)
    epochs: int = count(1)
    minibatch_size: int = count(1)
    lr: float = positive()
    adam_eps: float = positive()
    gamma: float = fraction()
    gae_lambda: float = fraction()
    clip_epsilon: float = positive()
    entropy_coeff: float = nonneg()
    critic_coeff: float = nonneg()
    loss_critic_type: str = choice(LOSS_CRITIC_TYPES)
    normalize_advantage: bool = MISSING
    max_grad_norm: float = positive()
    hidden: List[int] = setting(layer_widths)
    init_std: float = positive()
    init_std_release: float = positive()
    last_layer_gain: float = nonneg()
    obs_clip: float = positive()
    obs_stats_dtype: str = choice(OBS_STATS_DTYPES)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    trailing_frames: int = count(1)
    log_every_batches: int = count(1)
    checkpoint_every_frames: int = count(1)
    eval_every_frames: int = count(0)
    eval_bank: str = MISSING  # a frozen bank (bookrl.bank_checks)
    eval_n: int = count(0)
    torch_threads: int = count(1)
    precision: str = choice(UPDATE_PRECISIONS)
    learner: str = choice(LEARNERS)
    sb3: SB3Config = field(default_factory=SB3Config)
    collector: CollectorConfig = field(default_factory=CollectorConfig)


def check_frames_per_batch(frames_per_batch: int, num_envs: int) -> None:
    """A batch is whole steps of every env (the run's sizes, bookrl.training, check it too)."""
    if frames_per_batch % num_envs:
        raise BookRLError(f"train.frames_per_batch={frames_per_batch} must be a multiple of train.num_envs={num_envs}")


def batch(data: dict) -> None:
    t = data["train"]
    num_envs, steps, fpb = t["num_envs"], t["rollout_steps"], t["frames_per_batch"]
    check_frames_per_batch(fpb, num_envs)
    if t["total_frames"] < fpb:
        what = f"must be at least one batch (train.frames_per_batch = {num_envs} x {steps} = {fpb})"
        fail("train.total_frames", t["total_frames"], what)


def collectors(data: dict) -> None:
    """train.collector against the run's sizes and learner (bookrl.collectors.check_collector)."""
    check_collector(data["train"])


@dataclass
class LoggerConfig:
    backend: str = choice(LOGGER_BACKENDS)
    project: Optional[str] = None  # wandb only (conf/logger/wandb.yaml sets it)
    offline: Optional[bool] = None  # wandb only


@dataclass
class BenchConfig:
    warmup_steps: int = count(0)
    steps: int = count(1)
    reference: List[str] = field(default_factory=list)  # overrides of a reference model measured alongside
    repeats: int = count(1)
    contact_metrics: bool = MISSING
    mode: str = choice(BENCH_MODES)
    dynamic_steps: int = count(0)
    train_batches: int = count(1)


@dataclass
class CameraConfig:
    distance: float = positive()
    yaw: float = MISSING
    pitch: float = MISSING


@dataclass
class RolloutConfig:
    ids: Any = setting(condition_ids)  # a list of condition ids (a single id is accepted too)
    format: str = choice(VIDEO_FORMATS)
    every: int = count(1)
    width: int = count(1)
    height: int = count(1)
    side_by_side: bool = MISSING
    keyframes: bool = MISSING
    num_keyframes: int = count(2)
    overlay: bool = MISSING
    ghost: bool = MISSING
    hold_s: float = nonneg()
    camera: CameraConfig = field(default_factory=CameraConfig)


@dataclass
class ProtocolPoint:
    x: float = MISSING
    bank: str = MISSING  # a frozen bank (bookrl.bank_checks)
    paper: Dict[str, Optional[float]] = field(default_factory=dict)


@dataclass
class ProtocolRun:
    controller: str = MISSING
    checkpoints: Any = None  # a list of checkpoint paths (usually "${protocol.residual}")


@dataclass
class ProtocolConfig:
    """Union of the bank protocols' keys and the paired protocol's keys (each file sets its own)."""

    name: str = MISSING
    n: Optional[int] = count(1, default=None)
    # checkpoint paths (a single path is accepted too)
    residual: Any = setting(checkpoint_paths, default_factory=list)
    ppo_only: Any = setting(checkpoint_paths, default_factory=list)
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
    lateral_mm: Optional[float] = nonneg(default=None)
    yaw_deg: Optional[float] = nonneg(default=None)
    seed: Optional[int] = number(0, SEED_MAX, hi_open=True, what="seeds are integers in [0, 2^32)", default=None)
    shared_layout: Optional[bool] = None
    slot_error: Optional[str] = choice(PAIRED_SLOT_ERRORS, default=None)  # none | drawn
    controller_a: Optional[str] = None
    controller_b: Optional[str] = None


@dataclass
class ExportConfig:
    out: Optional[str] = None  # python -m bookrl.export export.out=DIR
    force: bool = False  # export into a non-empty DIR or over a shipped export (policies/NAME/)
