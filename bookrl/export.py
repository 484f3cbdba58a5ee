"""Export a trained policy for deployment: a self-contained TorchScript file plus its metadata.

    python -m bookrl.export checkpoint=PATH                 # -> <run dir>/policy.pt, policy_meta.json
    python -m bookrl.export checkpoint=PATH export.out=DIR  # -> DIR/policy.pt, DIR/policy_meta.json
    python -m bookrl.export +experiment=nominal             # nominal-only: policy_meta.json alone

`policy.pt` maps the raw 12-D observation (float32, batch x 12, exactly what
`bookrl.task.observation.observation` returns) to the deterministic 6-D action in [-1, 1]. The
checkpoint's frozen observation normalisation (running mean / std, clip 10) is inside it, computed
as `bookrl.policy.RunningObsNorm` computes it (variance = E[x^2] - E[x]^2 with E[x^2] clamped at
E[x]^2, std clamped at the transform's eps), followed by the actor's mean head and the tanh squash
of TorchRL's deterministic TanhNormal sample. `policy_meta.json` holds what a runtime needs around
the network (bookrl.runtime.ResidualRuntime reads it): controller mode, observation scales and book
pose (env.observation.book_pose), action unit sizes (= per-step limits), release threshold and
script, control / physics rates, nominal gains, robot and the frames trained. The last printed line is the output directory.
"""

from __future__ import annotations

import copy
import json
import sys
import warnings
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, OmegaConf
from torch import nn

from bookrl.cli import cli_guard, hydra_output_dir, run_main
from bookrl.control.fusion import ACTION_DIM
from bookrl.errors import BookRLError, require
from bookrl.policy import TANH_LIM, mean_network
from bookrl.runtime import META_FORMAT
from bookrl.task.observation import OBS_DIM


class FrozenPolicy(nn.Module):
    """Raw observation (B, 12) float32 -> deterministic action (B, 6) in [-1, 1]."""

    def __init__(self, mean_net: nn.Sequential, loc: torch.Tensor, scale: torch.Tensor, obs_clip: float, tanh_lim: float):
        super().__init__()
        self.net = mean_net
        self.register_buffer("loc", loc.detach().clone().to(torch.float32))
        self.register_buffer("scale", scale.detach().clone().to(torch.float32))
        self.obs_clip = float(obs_clip)
        self.tanh_lim = float(tanh_lim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = ((obs.to(torch.float32) - self.loc) / self.scale).clamp(-self.obs_clip, self.obs_clip)
        return torch.tanh(self.net(x)).clamp(-self.tanh_lim, self.tanh_lim)


def norm_loc_scale(vecnorm) -> tuple[torch.Tensor, torch.Tensor]:
    """(mean, std) float32 (12,) of a restored RunningObsNorm, exactly as its `_norm` uses them (decay = 1)."""
    from bookrl.policy import OBS_KEY

    require(float(vecnorm.decay) == 1.0, f"observation normaliser with decay {vecnorm.decay}; export supports decay = 1")
    loc = vecnorm._loc.get(OBS_KEY)
    second = vecnorm._var.get(OBS_KEY)  # VecNormV2 stores the running E[x^2] under "var"
    second = torch.maximum(second, loc.pow(2))  # RunningObsNorm's clamp
    scale = (second - loc.pow(2)).sqrt().clamp_min(vecnorm.eps)
    return loc.clone(), scale


def _restore(data, spec):
    """bookrl.checkpoint.restore_policy without TorchRL's multi-process sharing warning (single process here)."""
    from bookrl.checkpoint import restore_policy

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="VecNorm wasn't initialized")
        return restore_policy(data, spec)


def frozen_policy(data: dict, path="checkpoint") -> FrozenPolicy:
    """FrozenPolicy from a loaded checkpoint dict (bookrl.checkpoint.load)."""
    from torchrl.data import Bounded

    for key in ("actor", "obs_norm", "meta"):
        require(key in data, f"checkpoint '{path}' has no '{key}'; it was not written by bookrl.train")
    meta = data["meta"]
    require(
        meta.get("mode") in ("residual", "ppo_only"),
        f"checkpoint '{path}' has controller mode '{meta.get('mode')}'; export needs residual or ppo_only",
    )
    require(
        meta.get("obs_dim") == OBS_DIM and meta.get("act_dim") == ACTION_DIM,
        f"checkpoint '{path}' has observation/action size {meta.get('obs_dim')}/{meta.get('act_dim')}; "
        f"export needs {OBS_DIM}/{ACTION_DIM}",
    )
    spec = Bounded(low=-1.0, high=1.0, shape=(1, ACTION_DIM), dtype=torch.float32)
    try:
        actor, norm = _restore(data, spec)
    except (RuntimeError, KeyError, TypeError, ValueError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise BookRLError(f"checkpoint '{path}': policy does not load ({first[:160]})") from None
    vecnorm = norm[0]
    require(
        bool(vecnorm.initialized) and vecnorm._loc is not None,
        f"checkpoint '{path}' has no observation statistics (normaliser never initialised)",
    )
    loc, scale = norm_loc_scale(vecnorm)
    require(
        loc.shape == (OBS_DIM,) and bool(torch.isfinite(loc).all() and torch.isfinite(scale).all()),
        f"checkpoint '{path}' has invalid observation statistics (shape {tuple(loc.shape)} or non-finite)",
    )
    mlp = mean_network(actor)
    layers = [copy.deepcopy(m) for m in mlp]
    require(
        all(isinstance(m, (nn.Linear, nn.ReLU)) for m in layers),
        f"checkpoint '{path}': actor has layers other than Linear/ReLU; export does not support it",
    )
    clip = float(norm[1].high)
    return FrozenPolicy(nn.Sequential(*layers).eval(), loc, scale, clip, TANH_LIM).eval()


def reference_actions(data: dict, obs: torch.Tensor) -> torch.Tensor:
    """The in-sim path on raw observations: checkpoint normaliser (frozen) + actor, deterministic."""
    from tensordict import TensorDict
    from torchrl.data import Bounded
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from bookrl.policy import OBS_KEY

    spec = Bounded(low=-1.0, high=1.0, shape=(obs.shape[0], 6), dtype=torch.float32)
    actor, norm = _restore(data, spec)
    td = TensorDict({OBS_KEY: obs.to(torch.float32).clone()}, batch_size=[obs.shape[0]])
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        td = norm._step(td, td)  # what TransformedEnv.step applies to "next"
        return actor(td)["action"]


def build_meta(cfg: dict, mode: str, frames: int | None = None, checkpoint: str | None = None, norm: tuple | None = None) -> dict:
    """policy_meta.json content from a resolved config dict (the checkpoint's own, or the CLI's).

    The controller's part (action units, release threshold and script, nominal gains, fusion rule)
    is bookrl.control.pipeline.ControllerSpec's, the spec the simulation runs and the runtime reads back.
    """
    from bookrl.control.pipeline import ControllerSpec
    from bookrl.task import observation as O
    from bookrl.task.book_pose import book_pose_of

    env, robot = cfg["env"], cfg["robot"]
    c = env["control"]
    tip = robot.get("fingertip_ahead_m")
    spec = ControllerSpec.from_cfg(env, dict(cfg.get("nominal") or {}), mode, tip).to_meta()
    meta = {
        "format": META_FORMAT,
        "controller_mode": mode,
        "robot": str(robot["name"]),
        "frames_trained": None if frames is None else int(frames),
        "checkpoint": checkpoint,
        "observation": {
            "dim": O.OBS_DIM,
            "names": list(O.OBS_NAMES),
            "clip": O.OBS_CLIP,
            "scales": list(O.OBS_SCALES),
            "scale_units": list(O.OBS_SCALE_UNITS),
            "frame": "perceived slot frame: x from the shelf mouth toward the back, y along the row, z up",
            # env.observation.book_pose of training: true (a book pose per step) | from_tcp (TCP + grasp transform)
            "book_pose": book_pose_of(env),
        },
        "action": spec["action"],
        "per_step_limits": {
            **spec["per_step_limits"],
            "max_lead_m": float(c["max_lead_m"]),
            "max_lead_deg": float(c["max_lead_deg"]),
        },
        "rates": {"control_hz": int(env["control_hz"]), "physics_hz": int(env["physics_hz"])},
        "release": spec["release"],
        "nominal": spec["nominal"],
        "seat_depth_m": float(env["seat_depth_m"]),
        "gripper": {"finger_max_m": float(robot["finger_max_m"]), "opening": "sum of both finger positions / (2 * finger_max_m)"},
        "book_size_m": [float(env["book"]["depth_m"]), float(env["book"]["thickness_m"]), float(env["book"]["height_m"])],
    }
    if norm is not None:
        meta["normalisation"] = {
            "inside_policy": True,
            "mean": [float(v) for v in norm[0]],
            "std": [float(v) for v in norm[1]],
            "clip": float(norm[2]),
        }
    return meta


def export(cfg, out_dir: Path) -> dict:
    """Write policy.pt (unless nominal) and policy_meta.json into out_dir; return the meta dict."""
    from bookrl import checkpoint as ckpt

    out_dir = Path(out_dir)
    if cfg.checkpoint is None:
        mode = str(cfg.controller.mode)
        require(mode == "nominal", f"controller '{mode}' needs checkpoint=PATH (only +experiment=nominal exports without one)")
        meta = build_meta(OmegaConf.to_container(cfg, resolve=True), "nominal")
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "policy_meta.json").write_text(json.dumps(meta, indent=1))
        return meta
    path = str(cfg.checkpoint)
    data = ckpt.load(path)
    require(
        isinstance(data.get("config"), dict) and "env" in data["config"],
        f"checkpoint '{path}' has no saved config; it was not written by bookrl.train",
    )
    gate = bool(cfg.env.control.forward_gate)
    ckpt.check_forward_gate(data, path, gate)
    policy = frozen_policy(data, path)
    # Check the scripted module against the library path before writing anything.
    gen = torch.Generator().manual_seed(0)
    probe = torch.rand(256, OBS_DIM, generator=gen) * 2 - 1
    with warnings.catch_warnings():  # torch 2.x marks TorchScript deprecated; it is still the portable format
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        scripted = torch.jit.script(policy)
    with torch.no_grad():
        got = scripted(probe)
    want = reference_actions(data, probe)
    err = float((got - want).abs().max())
    require(err <= 1e-5, f"checkpoint '{path}': exported policy differs from the checkpoint's by {err:.2e}")
    config = copy.deepcopy(data["config"])
    # The forward gate is chosen where the policy runs (evaluation, too, takes it from the command line): a
    # policy trained without it may be deployed with it (+experiment=deployment sets it); one trained with it
    # is refused without it (above).
    config["env"]["control"]["forward_gate"] = gate
    # The stuck release, the release floor and the nominal's hover height, too, are rules of where the policy runs,
    # whatever it was trained with (+experiment=deployment_margin runs the deployment policy 5 mm above the board).
    config["env"]["control"]["stuck_release"] = OmegaConf.to_container(cfg.env.control.stuck_release, resolve=True)
    config["env"]["control"]["release_floor"] = bool(cfg.env.control.release_floor)
    # ... and the release ceiling and the release at rest (with the fingers' reach of the robot it runs on)
    config["env"]["control"]["release_ceiling"] = OmegaConf.to_container(cfg.env.control.release_ceiling, resolve=True)
    config["env"]["control"]["release_at_rest"] = bool(cfg.env.control.release_at_rest)
    config["robot"]["fingertip_ahead_m"] = float(cfg.robot.fingertip_ahead_m)
    config["env"]["grasp"]["hover_m"] = float(cfg.env.grasp.hover_m)
    meta = build_meta(
        config,
        str(data["meta"]["mode"]),
        frames=data.get("frames"),
        checkpoint=path,
        norm=(policy.loc.tolist(), policy.scale.tolist(), policy.obs_clip),
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    scripted.save(str(out_dir / "policy.pt"))
    (out_dir / "policy_meta.json").write_text(json.dumps(meta, indent=1))
    return meta


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard(frozen_bank=False)
def main(cfg: DictConfig) -> None:
    out = OmegaConf.select(cfg, "export.out")
    out_dir = Path(str(out)) if out is not None else hydra_output_dir()
    export(cfg, out_dir)
    print(str(out_dir))


def _argv_export_keys(argv: list[str]) -> list[str]:
    """`export.out=DIR` -> `++export.out=DIR`: conf/config.yaml has no `export` node (add or override)."""
    return ["++" + a if a.startswith("export.") else a for a in argv]


if __name__ == "__main__":
    sys.argv[1:] = _argv_export_keys(sys.argv[1:])
    run_main(main)
