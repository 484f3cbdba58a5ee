"""Evaluate a controller on a frozen scenario bank: one episode per condition.

    python -m bookrl.evaluate +experiment=nominal eval.bank=controller_3mm
    python -m bookrl.evaluate +experiment=residual checkpoint=PATH eval.bank=controller_3mm eval.n=500

Writes results.csv (one row per condition) and summary.json into the Hydra run dir and prints, as
its last line, one JSON object with the headline numbers (bookrl.evaluation does the work).
"""

from __future__ import annotations

import json

import hydra
from omegaconf import DictConfig

from bookrl.cli import cli_guard, hydra_output_dir, run_main
from bookrl.evaluation import evaluate


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard
def main(cfg: DictConfig) -> None:
    summary = evaluate(cfg, hydra_output_dir())
    print(json.dumps(summary))


if __name__ == "__main__":
    run_main(main)
