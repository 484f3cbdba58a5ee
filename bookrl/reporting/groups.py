"""Which line of the report's results table a summary belongs to: its Group (protocol, controller, training
budget, condition and the controller rules it ran with), how a line is labelled, and the order of the lines."""

from __future__ import annotations

from collections import defaultdict
from typing import NamedTuple

from bookrl.analysis import paper
from bookrl.analysis.labels import CONTROLLERS, PROTOCOLS

# Summaries written before they recorded env.grasp.hover_m were all made at the default hover, 2 mm (conf/env).
HOVER_MM_UNRECORDED = 2.0


class Group(NamedTuple):
    """What the rows of one line of the results table share (seeds of one controller differ only in seed)."""

    protocol: str
    controller: str
    budget_m: float | None  # training transitions in millions (0.1M steps); None: nominal, or not recorded
    fine_tuned: bool  # budget_m counts a fine-tuning of another policy (init_from), not the whole training
    clearance_mm: float
    perturbation_scale: float
    bank: str
    robot: str
    neighbours: str
    control_hz: int | None
    forward_gate: bool = False  # env.control.forward_gate (rows written before it: the paper's fusion)
    release_floor: bool = False  # env.control.release_floor (rows written before it: the paper's release signal)
    stuck_release: bool = False  # env.control.stuck_release.enabled (rows written before it: the paper's release)
    release_ceiling: bool = False  # env.control.release_ceiling.enabled (rows written before it: none)
    release_at_rest: bool = False  # env.control.release_at_rest (rows written before it: from the push's lead)
    settle_s: float = 0.0  # env.grasp.settle_s (rows written before it: no settle)
    hover_mm: float = HOVER_MM_UNRECORDED  # env.grasp.hover_m in mm
    substep_ramp: bool = False  # env.control.drive.substep_ramp (rows written before it: the target jumped)
    gravity_compensation: bool = False  # env.control.drive.gravity_compensation (rows written before it: off)
    wrench_limit: tuple | None = None  # env.control.drive.wrench_limit (rows written before it: the vendor limits)
    sampled_release: bool = False  # eval.release_action=sampled (rows written before it: deterministic)

    @classmethod
    def of(cls, r: dict) -> Group:
        frames = r.get("train_frames")
        hz = r.get("control_hz")
        return cls(
            r["protocol"],
            r["controller"],
            None if frames is None else round(float(frames) / 1e6, 1),
            bool(r.get("fine_tuned", False)),
            r["clearance_mm"],
            r["perturbation_scale"],
            str(r.get("bank") or ""),
            str(r.get("robot") or ""),
            str(r.get("neighbours") or ""),
            None if hz is None else int(hz),
            bool(r.get("forward_gate", False)) and r["controller"] != "nominal",  # a no-op for the nominal
            bool(r.get("release_floor", False)) and r["controller"] != "nominal",  # the nominal's own depth: a no-op
            bool(r.get("stuck_release", False)),
            bool(r.get("release_ceiling", False)),
            bool(r.get("release_at_rest", False)),
            float(r.get("settle_s", 0.0)),
            float(r.get("hover_mm", HOVER_MM_UNRECORDED)),
            bool(r.get("substep_ramp", False)),
            bool(r.get("gravity_compensation", False)),
            None if r.get("wrench_limit") is None else tuple(float(x) for x in r["wrench_limit"]),
            r.get("release_action", "deterministic") == "sampled" and r["controller"] != "nominal",  # no policy: a no-op
        )

    def controller_label(self) -> str:
        parts = []
        if self.budget_m is not None:
            parts.append(f"fine-tuned {self.budget_m:g}M" if self.fine_tuned else f"{self.budget_m:g}M")
        parts += [label for field_name, label in _RULE_LABELS if getattr(self, field_name)]
        if self.settle_s > 0:
            parts.append("settled grasp")
        if self.hover_mm != HOVER_MM_UNRECORDED:
            parts.append(f"{self.hover_mm:g} mm hover")
        if self.substep_ramp:
            parts.append("substep ramp")
        if self.gravity_compensation:
            parts.append("gravity compensated")
        if self.wrench_limit is not None:
            force, torque = _per_axis(self.wrench_limit[:3]), _per_axis(self.wrench_limit[3:])
            parts.append(f"servo capped at {force} N, {torque} N m")
        if self.sampled_release:
            parts.append("sampled release")
        return f"{self.controller} ({', '.join(parts)})" if parts else self.controller

    def paper_quote(self) -> str:
        if self.protocol not in PROTOCOLS:
            return ""
        return paper.summary_quote(self.protocol, self.controller, self.clearance_mm, self.perturbation_scale)


# the controller rules a label names when on, in this order
_RULE_LABELS = (
    ("forward_gate", "forward gate"),
    ("release_floor", "release floor"),
    ("stuck_release", "stuck release"),
    ("release_ceiling", "release ceiling"),
    ("release_at_rest", "release at rest"),
)


def _per_axis(values) -> str:
    """'25' when every axis has the same limit, else '25/25/40'."""
    return f"{values[0]:g}" if len(set(values)) == 1 else "/".join(f"{v:g}" for v in values)


def sort_key(key: Group):
    p = PROTOCOLS.index(key.protocol) if key.protocol in PROTOCOLS else len(PROTOCOLS)
    c = CONTROLLERS.index(key.controller) if key.controller in CONTROLLERS else len(CONTROLLERS)
    return (
        p,
        key.protocol,
        key.clearance_mm,
        key.perturbation_scale,
        key.bank,
        key.robot,
        key.neighbours,
        key.control_hz or 0,
        c,
        key.controller,
        key.fine_tuned,
        key.budget_m or 0.0,
        key.forward_gate,
        key.release_floor,
        key.stuck_release,
        key.release_ceiling,
        key.release_at_rest,
        key.settle_s,
        key.hover_mm,
        key.substep_ramp,
        key.gravity_compensation,
        key.wrench_limit or (),
        key.sampled_release,
    )


def condition_label(key: Group) -> str:
    parts = [f"{key.clearance_mm:g} mm", f"{key.perturbation_scale:g}× pert."]
    parts += [x for x in (key.robot, key.bank and f"`{key.bank}`") if x]
    if key.neighbours == "dynamic":
        parts.append("movable neighbours")
    if key.control_hz is not None and key.control_hz != 60:
        parts.append(f"{key.control_hz} Hz")
    return ", ".join(parts)


def group_rows(rows: list[dict]) -> dict[Group, list[dict]]:
    groups: dict[Group, list[dict]] = defaultdict(list)
    for r in rows:
        groups[Group.of(r)].append(r)
    return groups


def duplicate_seeds(key: Group, g: list[dict]) -> str | None:
    seeds = [r.get("seed") for r in g if r.get("seed") is not None]
    dup = sorted({s for s in seeds if seeds.count(s) > 1}, key=str)
    if not dup:
        return None
    return (
        f"{key.protocol}/{key.controller_label()} at {condition_label(key)}: seed(s) {', '.join(map(str, dup))} "
        "appear more than once (all counted)"
    )
