"""Typed configuration schema: Hydra structured configs for every group, and one validation pass.

The node dataclasses give every key of `conf/` its type; `conf/config.yaml` lists `bookrl_schema` first in its
defaults, so Hydra merges each group's YAML onto these typed nodes and OmegaConf rejects wrong types
(`env.control_hz=60.5`, `eval.n=true`, `env.clearance_mm=abc`) and unknown keys while composing. Default VALUES
live in the YAML files only: a field is `MISSING` when every YAML option of its group sets it. Fields with a default
are those some option of a group leaves out (e.g. `logger.project`, only in wandb.yaml; the protocol variants' own
keys) and the keys other work adds to `conf/env/default.yaml` (`env.contact`, `env.control.drive`): those must exist
in the schema before the YAML gains them, so they carry neutral defaults (null / false / {}).

Each node is defined once, in the module that owns what it configures: the task's own dataclasses where there is one
(env.success is bookrl.task.success.SuccessThresholds, nominal is bookrl.control.nominal.NominalConfig, ...), the
env group's other nodes in bookrl.env_config, the commands' groups in bookrl.command_config, the robot's in
bookrl.robot. A field carries its range as metadata (bookrl.config_fields: `positive()`, `count(1)`, `choice(...)`).

`validate(cfg)` is the range pass that types cannot express. `check_node` walks the dataclass tree beside the resolved
config and applies every field's check; after each group come the rules between settings (rates that divide, a
batch of whole env steps, a floor below the board, contact springs set in pairs, bank existence and size), and last
a frozen bank's fixed conditions not overridden (bookrl.bank_checks). Every command runs it before building any
scene; each failure is one line naming the key, the value and what is allowed (`BookRLError`, exit code 2 at the
command line).
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from dataclasses import dataclass, field
from typing import List, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from bookrl import bank_checks, config_fields, env_config
from bookrl.bank_checks import check_frozen_bank, frozen_banks_of  # noqa: F401  (importable from here too)
from bookrl.command_config import (
    UPDATE_PRECISIONS,  # noqa: F401  (importable from here too)
    BenchConfig,
    ControllerConfig,
    EvalConfig,
    ExportConfig,
    LoggerConfig,
    ProtocolConfig,
    RolloutConfig,
    TrainConfig,
    batch,
    collectors,
)
from bookrl.config_fields import SEED_MAX, fail, number, setting
from bookrl.config_fields import show as _show  # noqa: F401  (bookrl.cli writes values as the checks do)
from bookrl.control.nominal import NominalConfig
from bookrl.env_config import EnvConfig
from bookrl.errors import BookRLError, first_line
from bookrl.robot import RobotConfig

SCHEMA_NAME = "bookrl_schema"
assert config_fields.MISSING == MISSING  # the node modules mark unset keys without importing OmegaConf


def a_path(key: str, v) -> None:
    if not str(v).strip():
        fail(key, v, "must be a path to a checkpoint file (or null)")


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
    seed: int = number(0, SEED_MAX, hi_open=True, what=f"seeds are integers in [0, 2^32) = [0, {SEED_MAX - 1}]")
    checkpoint: Optional[str] = setting(a_path, default=None)
    resume: Optional[str] = setting(a_path, default=None)
    init_from: Optional[str] = setting(a_path, default=None)
    transfer: List[str] = field(default_factory=list)  # bound keys a policy may run with other values of (bookrl.binding)


def _writable(node: DictConfig) -> DictConfig:
    """OmegaConf makes the node of a frozen dataclass read-only; the task's frozen thresholds are nodes that the YAML
    and the overrides are merged onto, so their nodes take the flag of their parent (the objects stay frozen)."""
    node._set_flag("readonly", None)
    for key in node:
        child = node._get_node(key)
        if isinstance(child, DictConfig):
            _writable(child)
    return node


def register() -> None:
    ConfigStore.instance().store(name=SCHEMA_NAME, node=_writable(OmegaConf.structured(BookRLConfig)))


register()


# ------------------------------------------------------------------ the walker


@functools.cache
def _hints(node_type) -> dict:
    return typing.get_type_hints(node_type)


def _nullable(t) -> bool:
    return typing.get_origin(t) in (typing.Union, types.UnionType) and type(None) in typing.get_args(t)


def _node_type(t):
    """The dataclass of a nested node (t itself or Optional[t]), or None for a leaf."""
    for c in (t, *typing.get_args(t)):
        if dataclasses.is_dataclass(c):
            return c
    return None


def check_field(node_type, name: str, data: dict, prefix: str = "") -> None:
    """The check in the field's metadata on its value (a null where the type allows one is not checked), then the
    fields of a nested node."""
    f = node_type.__dataclass_fields__[name]
    value, hint = data[name], _hints(node_type)[name]
    check = f.metadata.get("check")
    if check is not None and not (value is None and _nullable(hint)):
        check(prefix + name, value)
    sub = _node_type(hint)
    if sub is not None and isinstance(value, dict):
        check_node(sub, value, f"{prefix}{name}.")


def check_node(node_type, data: dict, prefix: str = "") -> None:
    """Every field of the node, in the order the dataclass declares them."""
    for f in dataclasses.fields(node_type):
        check_field(node_type, f.name, data, prefix)


# The top-level keys in the order they are checked, each followed by the rules between its settings.
CHECK_ORDER = ("seed", "checkpoint", "resume", "init_from", "env", "controller", "nominal", "eval", "train")
CHECK_ORDER += ("logger", "bench", "rollout", "protocol")
RULES = {
    "env": env_config.ENV_RULES,
    "eval": (bank_checks.eval_bank,),
    "train": (batch, collectors, bank_checks.train_eval_bank),
    "protocol": (bank_checks.protocol_banks,),
}


# ------------------------------------------------------------------ validation


def validate(cfg, explicit: set[str] | None = None, frozen_bank: bool = True) -> None:
    """All range checks of a composed config, before any scene is built. Raises BookRLError (one line).

    explicit: dotted keys the user set on the command line (a frozen bank's fixed conditions may not
    be set to other values; without it, a value differing from conf/env/default.yaml counts as set).
    frozen_bank: the command evaluates on eval.bank / the protocol's banks (evaluate, rollout,
    protocol); train and bench sample their conditions from env.* and skip that check.
    """
    try:  # missing_keys, too, resolves interpolations
        missing = sorted(OmegaConf.missing_keys(cfg)) if OmegaConf.is_config(cfg) else []
        if missing:
            raise BookRLError(f"{missing[0]} has no value (???); set it in conf/ or on the command line")
        data = OmegaConf.to_container(cfg, resolve=True) if OmegaConf.is_config(cfg) else dict(cfg)
    except BookRLError:
        raise
    except Exception as err:  # an interpolation that does not resolve, or resolves to a wrong type
        raise BookRLError(f"config does not resolve: {first_line(err)}") from None
    _check_unknown_keys(data)
    for name in CHECK_ORDER:
        if data.get(name) is None and name in ("rollout", "protocol"):
            continue  # +rollout=default, +protocol=NAME only
        check_field(BookRLConfig, name, data)
        for rule in RULES.get(name, ()):
            rule(data)
    if frozen_bank:
        check_frozen_bank(cfg, data, explicit)


def _check_unknown_keys(data: dict) -> None:
    """Keys added with +key=value that the schema does not know (Hydra lets `+` add them)."""
    schema = _schema_keys()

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


def _schema_keys() -> dict:
    return OmegaConf.to_container(OmegaConf.structured(BookRLConfig), throw_on_missing=False)


def unknown_key_message(full_key: str) -> str:
    """'unknown key ...' with the closest known key, or the keys of its parent node."""
    import difflib

    parent, _, leaf = full_key.rpartition(".")
    node = _schema_keys()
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
