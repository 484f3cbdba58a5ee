"""Benchmark: the arithmetic floor of the PPO update at the paper's sizes on this machine.

    python experiments/throughput/update_floor.py [--threads 2] [--batch 8192] [--epochs 10] [--precision fp32|bf16]

Forward + backward + Adam step of two plain MLPs of the policy's sizes (12-256-256-6 actor mean and
12-256-256-1 critic, ReLU), one minibatch of `batch` samples per epoch, nothing else: what any PPO
update of this network must spend. Compare with `python -m bookrl.bench bench.mode=train`'s
update_s_per_batch. --precision bf16 runs the passes under a bf16 CPU autocast (train.precision=bf16).
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

import torch
from torch import nn

from bookrl.control.fusion import ACTION_DIM
from bookrl.policy import HIDDEN
from bookrl.task.observation import OBS_DIM


def mlp(out_dim: int) -> nn.Sequential:
    sizes = [OBS_DIM, *HIDDEN]
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers, nn.Linear(sizes[-1], out_dim))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=8192)
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--precision", choices=("fp32", "bf16"), default="fp32")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    actor, critic = mlp(ACTION_DIM), mlp(1)
    opt = torch.optim.Adam([*actor.parameters(), *critic.parameters()], lr=1e-4)
    x = torch.randn(args.batch, OBS_DIM)

    bf16 = args.precision == "bf16"

    def epoch():
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss = actor(x).float().square().mean() + critic(x).float().square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    for _ in range(3):
        epoch()
    t0 = time.perf_counter()
    for _ in range(args.repeats):
        epoch()
    per_epoch = (time.perf_counter() - t0) / args.repeats
    print(
        json.dumps(
            {
                "threads": args.threads,
                "precision": args.precision,
                "batch": args.batch,
                "epoch_s": round(per_epoch, 4),
                "update_floor_s_per_batch": round(per_epoch * args.epochs, 3),
            }
        )
    )


if __name__ == "__main__":
    main()
