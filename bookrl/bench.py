"""Throughput benchmark: the TorchRL env against the raw physics bound of the same scenes.

    python -m bookrl.bench env.num_envs=256 env.num_workers=2

Steps the batched env (zero residual on the nominal, partial resets as a collector does them), then
steps the same scenes with stepSimulation alone in the same workers (no control, IK, IPC payload or
TorchRL), and reports transitions/s of both, their ratio and where the env's time went. Last line:
one JSON object.

    python -m bookrl.bench env.num_envs=256 env.num_workers=2 bench.reference=[env.contact.static_maximal=false]

also measures a reference configuration in the same run and reports both raw bounds and their
ratio. The env runs as training runs it (no contact-fidelity metrics; bench.contact_metrics=true
measures what they cost).
The measurements are bookrl.benchmarks' (env_throughput, train_throughput).
"""

from __future__ import annotations

import json

import hydra
from omegaconf import DictConfig

from bookrl.benchmarks.env_throughput import bench
from bookrl.benchmarks.train_throughput import bench_train
from bookrl.cli import cli_guard, run_main


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard(frozen_bank=False)
def main(cfg: DictConfig) -> None:
    mode = str(cfg.bench.mode)
    print(json.dumps(bench_train(cfg) if mode == "train" else bench(cfg)))


if __name__ == "__main__":
    run_main(main)
