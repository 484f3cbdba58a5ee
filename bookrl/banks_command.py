"""The banks command: list the frozen scenario banks of banks/manifest.json, or (re)write it (--write).

Run as python -m bookrl.banks (bookrl/banks.py hands over to run() here); the banks themselves are bookrl.banks.
"""

from __future__ import annotations

from bookrl.banks import read_manifest, write_manifest
from bookrl.cli import cli_guard
from bookrl.robot import REPO_ROOT


def main():
    import argparse

    from omegaconf import OmegaConf

    from bookrl.robot import robot_from_cfg

    ap = argparse.ArgumentParser(description="List, verify or (re)write the frozen scenario banks.")
    ap.add_argument("--write", action="store_true", help="regenerate all banks and rewrite banks/manifest.json")
    args = ap.parse_args()
    env = OmegaConf.load(REPO_ROOT / "conf" / "env" / "default.yaml")
    dof = robot_from_cfg(OmegaConf.load(REPO_ROOT / "conf" / "robot" / "panda.yaml")).dof
    if args.write:
        write_manifest(env, dof)
    for name, entry in read_manifest().items():
        print(
            f"{name:22s} n={entry['n']:5d} clearance={entry['clearance_mm']:.2f} mm "
            f"scale={entry['perturbation_scale']:.1f} sha256={entry['sha256'][:12]}"
        )


def run() -> None:
    cli_guard(main)()


if __name__ == "__main__":
    run()
