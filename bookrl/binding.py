"""What a checkpoint's configuration binds where its policy runs: evaluation, rollout, protocols and export.

A policy is a map from observations to actions at a rate, for one robot, on top of one nominal controller. The
settings that define that map are recorded in the checkpoint's config and must be the same where it runs:

    robot.name                  the robot it commands
    env.control_hz              the rate its actions are applied at (an action is a per-step increment)
    env.control.unit_m/unit_deg the size of one action unit
    env.control.max_lead_m/deg  how far the commanded target may lead the arm
    nominal.*                   the controller its residual corrects (residual policies)

Two more may grow, never shrink: a policy trained with a settled grasp (env.grasp.settle_s) or a hover margin
over the base board (env.grasp.hover_m) runs with at least them; one trained without may run with them, which is
how +experiment=deployment_margin deploys the deployment policy. The controller mode, the observation's book pose
and the forward gate are checked by bookrl.checkpoint.check_compatible. The release rules around the policy (stuck
release, release floor, release ceiling, release at rest) and the physics (env.contact, env.physics_hz, the bank's
conditions) belong to where it runs and are not bound: evaluating a policy under other physics is a measurement.

A mismatch is one BookRLError line naming the key, the trained and the used value. A deliberate transfer (the Panda
policy on the xArm7) names the keys it lets differ, `transfer=[robot.name]`, and the summary records them
(`transfer: {key: {trained, used}}`).
"""

from __future__ import annotations

from omegaconf import OmegaConf

from bookrl.errors import BookRLError, require

BOUND_KEYS = (
    "robot.name",
    "env.control_hz",
    "env.control.unit_m",
    "env.control.unit_deg",
    "env.control.max_lead_m",
    "env.control.max_lead_deg",
)
BOUND_FOR_RESIDUAL = ("nominal",)  # the whole node: every gain of the nominal the residual was trained on
AT_LEAST_KEYS = ("env.grasp.settle_s", "env.grasp.hover_m")  # a missing key in an older checkpoint reads as 0
TRANSFERABLE = BOUND_KEYS + BOUND_FOR_RESIDUAL + AT_LEAST_KEYS


def _get(tree: dict, key: str, default=None):
    node = tree
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def _show(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ",".join(_show(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_show(v)}" for k, v in value.items()) + "}"
    return "null" if value is None else f"{value:g}" if isinstance(value, float) else str(value)


def transfer_keys(cfg) -> tuple[str, ...]:
    """The keys cfg's `transfer=[...]` lets differ from the checkpoint's (each one of TRANSFERABLE)."""
    keys = OmegaConf.select(cfg, "transfer", default=None) if OmegaConf.is_config(cfg) else cfg.get("transfer")
    keys = [] if keys is None else [str(k) for k in keys]
    for k in keys:
        if k not in TRANSFERABLE:
            raise BookRLError(f"transfer=[{','.join(keys)}]: '{k}' is not a bound key; allowed: {', '.join(TRANSFERABLE)}")
    return tuple(keys)


def differences(trained: dict, used: dict, mode: str) -> list[tuple[str, object, object]]:
    """(key, trained value, used value) of every bound key the two resolved configs disagree on, in BOUND order."""
    keys = BOUND_KEYS + (BOUND_FOR_RESIDUAL if mode == "residual" else ())
    out = [(k, _get(trained, k), _get(used, k)) for k in keys if _recorded(_get(trained, k), _get(used, k)) != _get(trained, k)]
    for k in AT_LEAST_KEYS:
        was, now = float(_get(trained, k, 0.0) or 0.0), float(_get(used, k, 0.0) or 0.0)
        if now < was:
            out.append((k, was, now))
    return out


def _recorded(was, now):
    """`now` restricted to what the checkpoint recorded: a key the schema gained since (in a node such as nominal)
    is not a difference; a missing or changed recorded key is."""
    if isinstance(was, dict) and isinstance(now, dict):
        return {k: _recorded(v, now[k]) for k, v in was.items() if k in now}
    return now


def _hint(key: str, value) -> str:
    if key == "robot.name":
        return f"robot={value}"
    if key.startswith("nominal"):
        return "the nominal it was trained with (conf/nominal/)"
    return f"{key}={_show(value)}"


def check_binding(data: dict, path, cfg) -> dict:
    """BookRLError naming the first bound key the checkpoint's config and cfg disagree on (unless cfg's transfer
    lists it); returns the transferred keys as {key: {"trained", "used"}} (empty without a transfer)."""
    trained = data.get("config")
    require(isinstance(trained, dict), f"checkpoint '{path}' has no saved config; it was not written by bookrl.train")
    used = OmegaConf.to_container(cfg, resolve=True) if OmegaConf.is_config(cfg) else dict(cfg)
    allowed = transfer_keys(cfg)
    moved = {}
    for key, was, now in differences(trained, used, str(data["meta"]["mode"])):
        if key in allowed:
            moved[key] = {"trained": was, "used": now}
            continue
        relation = "at least " if key in AT_LEAST_KEYS else ""
        raise BookRLError(
            f"checkpoint '{path}' was trained with {key}={_show(was)}, not {_show(now)}; it runs with {relation}"
            f"{_hint(key, was)}, or name the key in transfer=[{key}] to run it so deliberately"
        )
    return moved
