"""The export: a checkpoint's policy checked against the command's config, frozen, scripted, compared with the
library's path on probe observations, described (policy_meta.json) and written; the nominal alone writes its meta."""

from __future__ import annotations

import copy
import hashlib
import io
import json
import warnings
from pathlib import Path

import torch
from omegaconf import OmegaConf

from bookrl.errors import require
from bookrl.exporting.frozen import frozen_policy, reference_actions
from bookrl.exporting.meta import build_meta
from bookrl.exporting.out_dir import check_out_dir, write_atomically
from bookrl.task.observation import OBS_DIM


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
    scripted = _scripted_checked(policy, data, path)
    config = _deployed_config(data, cfg, gate)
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


def _scripted_checked(policy, data: dict, path: str):
    """The TorchScript of policy, checked against the library path before anything is written."""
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
    return scripted


def _deployed_config(data: dict, cfg, gate: bool) -> dict:
    """The checkpoint's config with the rules of where the policy runs taken from the command's cfg."""
    config = copy.deepcopy(data["config"])
    # The forward gate is chosen where the policy runs (evaluation, too, takes it from the command line): a
    # policy trained without it may be deployed with it (+experiment=deployment sets it); one trained with it
    # is refused without it (export checks that first).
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
    return config
