"""The PPO update with TorchRL's pieces: ClipPPOLoss, GAE, Adam, a replay buffer sampled without replacement.

loss_module, gae, optim, params = make_ppo(cfg.train, actor, critic)
diagnostics = ppo_update(run, batch)     # GAE, then train.epochs passes in minibatches
"""

from __future__ import annotations

import collections
import contextlib

import torch

PPO_DIAGNOSTICS = (
    "loss_objective",
    "loss_critic",
    "loss_entropy",
    "entropy",
    "kl_approx",
    "clip_fraction",
    "explained_variance",
)  # ClipPPOLoss outputs logged as ppo/<key> (those it returns)


def make_ppo(t, actor, critic):
    """(ClipPPOLoss, GAE, Adam over the loss's parameters, that parameter list) with every coefficient from t."""
    from torchrl.objectives import ClipPPOLoss
    from torchrl.objectives.value import GAE

    loss_module = ClipPPOLoss(
        actor,
        critic,
        clip_epsilon=float(t.clip_epsilon),
        entropy_bonus=True,
        entropy_coeff=float(t.entropy_coeff),
        critic_coeff=float(t.critic_coeff),
        loss_critic_type=str(t.loss_critic_type),
        normalize_advantage=bool(t.normalize_advantage),
    )
    gae = GAE(gamma=float(t.gamma), lmbda=float(t.gae_lambda), value_network=critic, average_gae=False)
    params = list(loss_module.parameters())
    optim = torch.optim.Adam(params, lr=float(t.lr), eps=float(t.adam_eps))
    return loss_module, gae, optim, params


@contextlib.contextmanager
def intra_op_threads(n: int):
    """torch's intra-op thread count set to n inside, restored after. The update runs on train.torch_threads;
    collection keeps the one thread an env sets (bookrl.kinematics.set_single_thread: batched IK beside the
    workers). Set once at the start instead, the first periodic evaluation's env put the update on one thread
    for the rest of the run (0.31 -> 0.45-0.50 s per batch from 2M transitions on, docs/performance.md)."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def update_dtype(precision: str) -> torch.dtype:
    """The PPO update's matrix-product dtype for train.precision: auto = bf16 where the CPU has AMX tiles
    (bf16 products ~2.5x faster than fp32 there, measured: docs/performance.md), else fp32 (without AMX,
    bf16 is emulated and slower)."""
    if precision == "auto":
        amx = getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)()
        precision = "bf16" if amx else "fp32"
    return torch.bfloat16 if precision == "bf16" else torch.float32


def ppo_update(run, batch) -> dict:
    """GAE on the batch (run: a bookrl.training.Run), then train.epochs passes over it in minibatches; per-minibatch diagnostics.

    With a bf16 train.precision the loss's network passes run under a CPU autocast (policy.MixedPrecisionMLP
    keeps their output layers, and so every log-probability, ratio and loss, in fp32; Adam's state and the
    weights stay fp32). GAE and collection always run in fp32."""
    t = run.cfg.train
    with torch.no_grad():
        run.gae(batch)
    flat = batch.reshape(-1)
    # One minibatch per epoch (the paper's sizes): the whole batch is the minibatch, and a shuffled copy of it
    # (what the buffer's sampler without replacement returns) gives the same loss up to summation order, so
    # the ~9 % of the update that the shuffle and gather cost is skipped (the loss clones what it changes).
    whole = run.sizes.minibatch == run.sizes.frames_per_batch
    if not whole:
        run.buffer.empty()
        run.buffer.extend(flat)
    diag = collections.defaultdict(list)
    dtype = update_dtype(str(t.precision))
    for _ in range(int(t.epochs)):
        for _ in range(run.sizes.frames_per_batch // run.sizes.minibatch):
            with torch.autocast("cpu", dtype=dtype, enabled=dtype != torch.float32):
                out = run.loss_module(flat if whole else run.buffer.sample())
            loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
            run.optim.zero_grad()
            loss.backward()
            gn = torch.nn.utils.clip_grad_norm_(run.params, float(t.max_grad_norm))
            run.optim.step()
            for k in PPO_DIAGNOSTICS:
                if k in out.keys():
                    diag[k].append(float(out[k].detach().mean()))
            diag["grad_norm"].append(float(gn))
    return diag
