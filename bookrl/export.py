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

The output directory must be new or empty, and not a shipped export (a folder of policies/ that policies/manifest.json
lists), unless export.force=true; both files are written to temporary files and renamed into place together.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import os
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


def shipped_export(out_dir: Path) -> str | None:
    """'MANIFEST: NAME' when out_dir is (or is inside) a shipped policy's folder NAME/, one that the manifest.json
    beside it lists (policies/NAME/ of policies/manifest.json); else None."""
    from bookrl.manifest import MANIFEST, _entries

    path = Path(out_dir).resolve()
    for folder in (path, *path.parents):
        manifest = folder.parent / MANIFEST
        if folder == folder.parent or not manifest.is_file():
            continue
        with contextlib.suppress(BookRLError, OSError):  # some other manifest.json: not a policy manifest
            for entry in _entries(manifest):
                files = [str(f.get("file", "")) for f in entry.get("export", []) if isinstance(f, dict)]
                names = {str(entry.get("file", "")).removesuffix(".pt"), *(f.split("/")[0] for f in files)}
                if folder.name in names:
                    return f"{manifest}: {folder.name}"
    return None


def check_out_dir(out_dir: Path, force: bool, own=()) -> None:
    """out_dir is new or empty (but for the names in own, which this run itself wrote), and no shipped export:
    else BookRLError naming it, unless force."""
    if force:
        return
    shipped = shipped_export(out_dir)
    require(
        shipped is None,
        f"export.out={out_dir} is a shipped policy's export ({shipped}); export elsewhere, or export.force=true to replace it",
    )
    require(not out_dir.exists() or out_dir.is_dir(), f"export.out={out_dir} is a file, not a directory")
    held = sorted(p.name for p in out_dir.iterdir() if p.name not in own) if out_dir.is_dir() else []
    require(
        not held,
        f"export.out={out_dir} is not empty (holds {', '.join(held[:3])}); export into a new directory, "
        "or export.force=true to overwrite",
    )


def write_atomically(out_dir: Path, writers: dict) -> None:
    """{file name: writer(path)} into out_dir: every file written to a temporary name first, then all renamed into
    place. On an error nothing stays of them (nor out_dir, if this made it)."""
    created = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = {name: out_dir / f".{name}.tmp-{os.getpid()}" for name in writers}
    try:
        for name, write in writers.items():
            write(tmp[name])
        for name in writers:
            os.replace(tmp[name], out_dir / name)
    except BaseException:
        for t in tmp.values():
            t.unlink(missing_ok=True)
        if created:
            with contextlib.suppress(OSError):
                out_dir.rmdir()
        raise


def _meta_writer(meta: dict):
    return lambda p: p.write_text(json.dumps(meta, indent=1))


def export(cfg, out_dir: Path, own=()) -> dict:
    """Write policy.pt (unless nominal) and policy_meta.json into out_dir (new or empty, no shipped export; but for
    the names in own, or with export.force=true); return the meta dict."""
    from bookrl import checkpoint as ckpt

    out_dir = Path(out_dir)
    force = bool(OmegaConf.select(cfg, "export.force", default=False))
    if cfg.checkpoint is None:
        mode = str(cfg.controller.mode)
        require(mode == "nominal", f"controller '{mode}' needs checkpoint=PATH (only +experiment=nominal exports without one)")
        check_out_dir(out_dir, force, own)
        meta = build_meta(OmegaConf.to_container(cfg, resolve=True), "nominal")
        write_atomically(out_dir, {"policy_meta.json": _meta_writer(meta)})
        return meta
    path = str(cfg.checkpoint)
    data = ckpt.load(path)
    require(
        isinstance(data.get("config"), dict) and "env" in data["config"],
        f"checkpoint '{path}' has no saved config; it was not written by bookrl.train",
    )
    check_out_dir(out_dir, force, own)
    gate = bool(cfg.env.control.forward_gate)
    ckpt.check_forward_gate(data, path, gate)
    from bookrl.binding import check_binding, transfer_keys

    require(not transfer_keys(cfg), "transfer=[...] is for evaluate and rollout; an export describes the policy as trained")
    check_binding(data, path, cfg)  # the robot, rate, action units and nominal the command names are the policy's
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
    buf = io.BytesIO()
    torch.jit.save(scripted, buf)
    blob = buf.getvalue()
    # the export's identity: the runtime loads policy.pt only with the meta that records its sha256
    meta["policy_sha256"] = hashlib.sha256(blob).hexdigest()
    meta["checkpoint_sha256"] = ckpt.identity(data)
    write_atomically(out_dir, {"policy.pt": lambda p: p.write_bytes(blob), "policy_meta.json": _meta_writer(meta)})
    return meta


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard(frozen_bank=False)
def main(cfg: DictConfig) -> None:
    out = OmegaConf.select(cfg, "export.out")
    own = ()
    if out is None:  # its own run dir, which Hydra has just written its config and log into
        from hydra.core.hydra_config import HydraConfig

        own = (".hydra", f"{HydraConfig.get().job.name}.log")
    out_dir = Path(str(out)) if out is not None else hydra_output_dir()
    export(cfg, out_dir, own)
    print(str(out_dir))


def _argv_export_keys(argv: list[str]) -> list[str]:
    """`export.out=DIR` -> `++export.out=DIR`: conf/config.yaml has no `export` node (add or override)."""
    return ["++" + a if a.startswith("export.") else a for a in argv]


if __name__ == "__main__":
    sys.argv[1:] = _argv_export_keys(sys.argv[1:])
    run_main(main)
