"""Rollout videos (MP4 / GIF) and matched key frames of chosen conditions of a frozen bank.

    python -m bookrl.rollout +experiment=nominal
    python -m bookrl.rollout +experiment=residual checkpoint=PATH rollout.ids=[0,1]
    python -m bookrl.rollout +experiment=residual checkpoint=PATH rollout.side_by_side=true rollout.keyframes=true
    python -m bookrl.rollout +experiment=nominal rollout.format=gif eval.bank=deploy_3p84mm rollout.ids=[3]

Options live in conf/rollout/default.yaml (composed automatically as +rollout=default). Each chosen row
of `eval.bank` is run once per controller in its own scene (robot meshes loaded: env.visuals=true,
in-process scenes) with a frame every `rollout.every` control steps and a text overlay (controller,
time, phase, insertion depth, outcome). Files go into the Hydra run dir; the last stdout line is one
JSON object naming them and the episodes' outcomes.
The work is bookrl.video's (recording, overlay, writers, rollout).
"""

from __future__ import annotations

import json
import sys

import hydra
from omegaconf import DictConfig

from bookrl.cli import cli_guard, hydra_output_dir, run_main
from bookrl.errors import require
from bookrl.video.rollout import rollout


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard
def main(cfg: DictConfig) -> None:
    require(cfg.get("rollout", None) is not None, "rollout options missing; add +rollout=default")
    summary = rollout(cfg, hydra_output_dir())
    print(json.dumps(summary), flush=True)


def with_rollout_defaults(argv: list[str]) -> list[str]:
    """Compose conf/rollout/default.yaml unless the command line picks a rollout config itself."""
    if any(a.split("=", 1)[0].lstrip("+~") == "rollout" for a in argv[1:] if "=" in a):
        return argv
    return argv + ["+rollout=default"]


if __name__ == "__main__":
    sys.argv = with_rollout_defaults(sys.argv)
    run_main(main)
