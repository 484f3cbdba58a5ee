"""Export a trained policy for deployment: a self-contained TorchScript file plus its metadata.

    python -m bookrl.export checkpoint=PATH                 # -> <run dir>/policy.pt, policy_meta.json
    python -m bookrl.export checkpoint=PATH export.out=DIR  # -> DIR/policy.pt, DIR/policy_meta.json
    python -m bookrl.export +experiment=nominal             # nominal-only: policy_meta.json alone

`policy.pt` maps the raw 12-D observation (float32, batch x 12, exactly what
`bookrl.task.observation.observation` returns) to the deterministic 6-D action in [-1, 1]. The
checkpoint's frozen observation normalisation (running mean / std, clip 10) is inside it, computed
as `bookrl.policy.RunningObsNorm` computes it (variance = E[x^2] - E[x]^2 with E[x^2] clamped at
E[x]^2, std clamped at the transform's eps), followed by the actor's mean head and the tanh squash
of TorchRL's deterministic TanhNormal sample. A train.learner=sb3 checkpoint's is SB3 VecNormalize's
(obs - mean) / sqrt(var + 1e-8) in float64, then its action squash: tanh, or the clip to [-1, 1] of
SB3's diagonal Gaussian (meta action_squash). `policy_meta.json` holds what a runtime needs around
the network (bookrl.runtime.ResidualRuntime reads it): controller mode, observation scales and book
pose (env.observation.book_pose), action unit sizes (= per-step limits), release threshold and
script, control / physics rates, nominal gains, robot and the frames trained. The last printed line is the output directory.

The output directory must be new or empty, and not a shipped export (a folder of policies/ that policies/manifest.json
lists), unless export.force=true; both files are written to temporary files and renamed into place together.
The work is bookrl.exporting's (frozen, meta, out_dir, export).
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from bookrl.cli import cli_guard, hydra_output_dir, run_main
from bookrl.exporting.export import export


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
