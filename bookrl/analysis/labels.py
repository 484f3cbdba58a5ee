"""Names of the evaluation protocols and the controllers, and how they are shown: one definition each.

Imported by the protocol command, the report, the figures, the rollout videos and
the results scripts' job lists (bookrl.joblist); tests check them against conf/protocol/ and the controller modes.
"""

from __future__ import annotations

# The paper's evaluation protocols in its order (SPEC "Evaluation protocols"), one conf/protocol/NAME.yaml each.
PROTOCOLS = ("controller_comparison", "robustness_clearance", "robustness_perturbation", "deployment_matched", "paired")

# The controller modes (bookrl.control.fusion.MODES) in display order: baseline, ablation, ours.
CONTROLLERS = ("nominal", "ppo_only", "residual")

# Display names of the controllers in figures, videos and key frames.
CONTROLLER_LABELS = {"nominal": "Nominal-only", "ppo_only": "PPO-only", "residual": "Residual PPO"}


# The physical quantities behind every success rate (per-episode maxima of each results row, summarised over a
# run as median / p90 / max): summary key -> (results field, report column).
CONTACT_SUMMARY = {
    "overlap_mm": ("lateral_overlap_mm", "lateral overlap (mm)"),
    "vertical_overlap_mm": ("vertical_overlap_mm", "vertical overlap (mm)"),
    "peak_force_n": ("peak_force_n", "peak shelf force (N)"),
    "max_slip_mm": ("max_slip_mm", "in-hand slip (mm)"),
}


def controller_label(name: str) -> str:
    """Display name of a controller (the name itself when it is not one of CONTROLLERS)."""
    return CONTROLLER_LABELS.get(name, name)
