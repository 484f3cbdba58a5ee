"""The paper's evaluation protocols, one command each (SPEC "Evaluation protocols").

    python -m bookrl.protocol +protocol=controller_comparison protocol.residual=[a.pt,b.pt,c.pt] protocol.ppo_only=[...]
    python -m bookrl.protocol +protocol=robustness_clearance protocol.residual=[a.pt,b.pt,c.pt]
    python -m bookrl.protocol -m +protocol=robustness_clearance protocol.point=1,2,3,4,5 hydra/launcher=joblib ...
    python -m bookrl.protocol +protocol=robustness_perturbation protocol.residual=[...]
    python -m bookrl.protocol +protocol=deployment_matched protocol.residual=[...]
    python -m bookrl.protocol +protocol=paired protocol.residual=[a.pt]

Every (controller, checkpoint) is evaluated on the same frozen bank of each sweep point. Written into
the Hydra run dir: results/<bank>__<run>.csv (one row per condition), protocol_summary.json (one
summary per run, the schema bookrl.reporting reads), aggregate.json (mean and sample SD over the
checkpoints of each controller), figures (PNG + PDF); the paired protocol writes paired.json,
paired_table.csv / .md and paired_conditions.csv instead. The last stdout line is one JSON object.
Controllers other than nominal are skipped, with a note on stderr, when no checkpoint is given.
The protocols themselves live in bookrl.protocols (bank.py, paired.py; runs.py, writers.py).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from bookrl.analysis.labels import PROTOCOLS
from bookrl.cli import cli_guard, hydra_output_dir, run_main
from bookrl.errors import BookRLError, require
from bookrl.protocols.bank import collect_sweep, run_bank_protocol
from bookrl.protocols.paired import run_paired


class SweepCollector(Callback):
    """Hydra callback of the sweep protocols: after a multirun, aggregate the jobs' protocol_summary.json
    files (one per sweep point) and draw the whole sweep's figure into the sweep dir."""

    def on_multirun_end(self, config, **kwargs):
        sweep_dir = Path(str(config.hydra.sweep.dir))
        try:
            summary = collect_sweep(config.protocol, sweep_dir)
        except (BookRLError, ValueError, OSError) as err:
            print(f"error: collecting the sweep in {sweep_dir}: {err}", file=sys.stderr)
            return
        print(json.dumps(summary), flush=True)


# ------------------------------------------------------------------ entry point


def run_protocol(cfg: DictConfig, out_dir: Path) -> dict:
    p = cfg.get("protocol", None)
    require(
        p is not None and p.get("name", None) is not None,
        f"no protocol chosen; use +protocol=NAME with NAME one of: {', '.join(PROTOCOLS)}",
    )
    if str(p.name) == "paired":
        return run_paired(cfg, out_dir)
    return run_bank_protocol(cfg, out_dir)


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard
def main(cfg: DictConfig) -> None:
    summary = run_protocol(cfg, hydra_output_dir())
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    run_main(main)
