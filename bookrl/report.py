"""Collect evaluation summaries into one markdown report next to the paper's numbers.

Usage::

    python -m bookrl.report DIR [DIR ...] [--out PATH]

Each DIR is searched recursively for

- ``summary.json``: one protocol result (keys: protocol, controller, robot, bank,
  n, clearance_mm, perturbation_scale, success_rate in [0, 1], ci_low, ci_high;
  optional seed, checkpoint, failures {mode: count}, wall_s);
- ``protocol_summary.json``: a list of such dicts;
- ``paired.json``: the paired protocol ({"protocol": "paired", "table": {...},
  "marginal": {level: {controller: rate}}}, optional "controller_a" /
  "controller_b" naming the table's A and B).

Rows are grouped by protocol, controller, training budget (``train_frames``, shown
beside the controller: residual (10M)), clearance, perturbation scale, bank, robot,
neighbours and control rate; several seeds in a group are shown as mean +- sample SD,
a single result as its rate with the Wilson 95 % interval. Beside them: failure modes, and the physical
quantities behind each rate (overlap, shelf force, in-hand slip: median / p90 of the per-episode maxima).
The report (default ``DIR/report.md`` of the first DIR) also links every ``*.png`` found under the DIRs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections import defaultdict
from pathlib import Path
from typing import NamedTuple

from bookrl.analysis import paper
from bookrl.analysis.labels import CONTACT_SUMMARY, CONTROLLERS, PROTOCOLS
from bookrl.analysis.stats import seed_aggregate, wilson_interval

SUMMARY_NAMES = ("summary.json", "protocol_summary.json", "paired.json")
REQUIRED = ("protocol", "controller", "n", "clearance_mm", "perturbation_scale", "success_rate")


class ReportError(Exception):
    """Bad input; reported as one line on stderr with exit code 2."""


# ------------------------------------------------------------------ loading


def _find_files(dirs: list[Path]) -> list[Path]:
    seen, out = set(), []
    for d in dirs:
        for dirpath, dirnames, filenames in os.walk(d):
            dirnames.sort()
            for fn in sorted(filenames):
                if fn in SUMMARY_NAMES:
                    p = Path(dirpath) / fn
                    key = p.resolve()
                    if key not in seen:  # overlapping DIR arguments
                        seen.add(key)
                        out.append(p)
    return out


def _find_pngs(dirs: list[Path]) -> list[Path]:
    seen, out = set(), []
    for d in dirs:
        for p in sorted(d.rglob("*.png")):
            if p.resolve() not in seen:
                seen.add(p.resolve())
                out.append(p)
    return out


def _load_json(path: Path):
    try:
        with open(path) as fh:
            return json.load(fh)
    except json.JSONDecodeError as exc:
        raise ReportError(f"invalid JSON in {path}: {exc.msg} (line {exc.lineno})") from None
    except OSError as exc:
        raise ReportError(f"cannot read {path}: {exc.strerror}") from None


def _number(d: dict, key: str, path: Path, where: str) -> float:
    val = d.get(key)
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
        raise ReportError(f"{path}{where}: {key!r} must be a finite number, got {val!r}")
    return float(val)


def _validate_row(d, path: Path, where: str = "") -> dict:
    if not isinstance(d, dict):
        raise ReportError(f"{path}{where}: expected a JSON object, got {type(d).__name__}")
    missing = [k for k in REQUIRED if k not in d]
    if missing:
        raise ReportError(f"{path}{where}: missing key(s) {', '.join(missing)}")
    row = dict(d)
    row["n"] = int(_number(d, "n", path, where))
    if row["n"] <= 0:
        raise ReportError(f"{path}{where}: 'n' must be positive, got {d['n']!r}")
    for k in ("clearance_mm", "perturbation_scale", "success_rate"):
        row[k] = _number(d, k, path, where)
    if not 0.0 <= row["success_rate"] <= 1.0:
        raise ReportError(f"{path}{where}: 'success_rate' must be a fraction in [0, 1], got {d['success_rate']!r}")
    if "ci_low" in d and "ci_high" in d:
        row["ci_low"] = _number(d, "ci_low", path, where)
        row["ci_high"] = _number(d, "ci_high", path, where)
    else:
        k = round(row["success_rate"] * row["n"])
        row["ci_low"], row["ci_high"] = wilson_interval(k, row["n"])
    row["protocol"], row["controller"] = str(d["protocol"]), str(d["controller"])
    row["_path"] = path
    return row


def _validate_paired(d, path: Path) -> dict:
    if not isinstance(d, dict) or not isinstance(d.get("table"), dict):
        raise ReportError(f"{path}: paired.json needs a 'table' object")
    t = d["table"]
    for k in ("both_succeed", "both_fail", "a_only", "b_only", "n"):
        _number(t, k, path, ".table")
    _number(t, "p_value", path, ".table")
    marginal = d.get("marginal", {})
    if not isinstance(marginal, dict) or not all(isinstance(v, dict) for v in marginal.values()):
        raise ReportError(f"{path}: 'marginal' must map level -> {{controller: rate}}")
    return {
        "table": t,
        "marginal": marginal,
        "a": str(d.get("controller_a", "A")),
        "b": str(d.get("controller_b", "B")),
        "_path": path,
    }


def load_results(dirs: list[Path]) -> tuple[list[dict], list[dict]]:
    rows, paired = [], []
    for path in _find_files(dirs):
        data = _load_json(path)
        if path.name == "summary.json":
            rows.append(_validate_row(data, path))
        elif path.name == "protocol_summary.json":
            if not isinstance(data, list):
                raise ReportError(f"{path}: expected a JSON list of summaries")
            rows.extend(_validate_row(d, path, f"[{i}]") for i, d in enumerate(data))
        else:
            paired.append(_validate_paired(data, path))
    return rows, paired


# ------------------------------------------------------------------ formatting


def _pct(x: float, digits: int = 2) -> str:
    return f"{100.0 * x:.{digits}f}"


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


def _sort_key(key: Group):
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


def _condition(key: Group) -> str:
    parts = [f"{key.clearance_mm:g} mm", f"{key.perturbation_scale:g}× pert."]
    parts += [x for x in (key.robot, key.bank and f"`{key.bank}`") if x]
    if key.neighbours == "dynamic":
        parts.append("movable neighbours")
    if key.control_hz is not None and key.control_hz != 60:
        parts.append(f"{key.control_hz} Hz")
    return ", ".join(parts)


def _ours(rows: list[dict]) -> str:
    if len(rows) == 1:
        r = rows[0]
        return f"{_pct(r['success_rate'])} [{_pct(r['ci_low'], 1)}, {_pct(r['ci_high'], 1)}]"
    agg = seed_aggregate([r["success_rate"] for r in rows])
    return f"{_pct(agg['mean'])} ± {_pct(agg['sd'])} ({agg['n_seeds']} seeds)"


def _n(rows: list[dict]) -> str:
    ns = sorted({r["n"] for r in rows})
    if len(ns) == 1:
        return str(ns[0]) if len(rows) == 1 else f"{ns[0]} × {len(rows)}"
    return "/".join(str(r["n"]) for r in rows)


def _md_link(target: str) -> str:
    return f"<{target}>" if any(ch in target for ch in " ()<>") else target


def _group_rows(rows: list[dict]) -> dict[Group, list[dict]]:
    groups: dict[Group, list[dict]] = defaultdict(list)
    for r in rows:
        groups[Group.of(r)].append(r)
    return groups


def _duplicate_seeds(key: Group, g: list[dict]) -> str | None:
    seeds = [r.get("seed") for r in g if r.get("seed") is not None]
    dup = sorted({s for s in seeds if seeds.count(s) > 1}, key=str)
    if not dup:
        return None
    return (
        f"{key.protocol}/{key.controller_label()} at {_condition(key)}: seed(s) {', '.join(map(str, dup))} "
        "appear more than once (all counted)"
    )


def _results_table(groups: dict[Group, list[dict]], warnings: list[str]) -> list[str]:
    lines = ["| protocol | condition | controller | ours (%) | n | paper (%) |", "|---|---|---|---|---|---|"]
    for key in sorted(groups, key=_sort_key):
        g = groups[key]
        dup = _duplicate_seeds(key, g)
        if dup:
            warnings.append(dup)
        quote = key.paper_quote() or "—"
        lines.append(f"| {key.protocol} | {_condition(key)} | {key.controller_label()} | {_ours(g)} | {_n(g)} | {quote} |")
    return lines + [""]


def _failure_table(groups: dict[Group, list[dict]]) -> list[str]:
    failure_groups = [(k, g) for k, g in groups.items() if any(r.get("failures") for r in g)]
    if not failure_groups:
        return []
    lines = [
        "## Failure modes (counts summed over seeds)",
        "",
        "| protocol | condition | controller | failures |",
        "|---|---|---|---|",
    ]
    for key, g in sorted(failure_groups, key=lambda kg: _sort_key(kg[0])):
        tot: dict[str, int] = defaultdict(int)
        for r in g:
            for mode, cnt in (r.get("failures") or {}).items():
                tot[str(mode)] += int(cnt)
        txt = ", ".join(f"{m}: {c}" for m, c in sorted(tot.items(), key=lambda mc: -mc[1]))
        lines.append(f"| {key.protocol} | {_condition(key)} | {key.controller_label()} | {txt} |")
    return lines + [""]


# summary key -> column (per-episode maxima, median / p90 / max over the run)
PHYSICS_COLUMNS = {key: column for key, (_, column) in CONTACT_SUMMARY.items()}


def _median_p90(g: list[dict], key: str) -> str:
    """'median / p90' of a per-episode maximum (the mean over seeds of each); '—' where a run did not measure it."""
    dists = [r.get(key) for r in g]
    if not dists or any(not isinstance(d, dict) for d in dists):
        return "—"
    med = sum(float(d["median"]) for d in dists) / len(dists)
    p90 = sum(float(d["p90"]) for d in dists) / len(dists)
    return f"{med:.2f} / {p90:.2f}"


def _physics_table(groups: dict[Group, list[dict]]) -> list[str]:
    """The physical quantities behind each success rate: how deep the book sank into the shelf, how hard it
    pushed, how far it slid in the hand (bookrl.evaluation: every results row has its episode's maxima)."""
    measured = [(k, g) for k, g in groups.items() if any(isinstance(r.get(c), dict) for r in g for c in PHYSICS_COLUMNS)]
    if not measured:
        return []
    lines = [
        "## Physical quantities (per-episode maxima: median / p90 over conditions; several seeds: their mean)",
        "",
        "| protocol | condition | controller | " + " | ".join(PHYSICS_COLUMNS.values()) + " |",
        "|---|---|---|" + "---|" * len(PHYSICS_COLUMNS),
    ]
    for key, g in sorted(measured, key=lambda kg: _sort_key(kg[0])):
        cells = " | ".join(_median_p90(g, c) for c in PHYSICS_COLUMNS)
        lines.append(f"| {key.protocol} | {_condition(key)} | {key.controller_label()} | {cells} |")
    return lines + [""]


def _paired_section(pr: dict, out_path: Path) -> list[str]:
    t, a, b = pr["table"], pr["a"], pr["b"]
    n = int(t["n"])
    rel = os.path.relpath(pr["_path"], out_path.parent)
    lines = [
        f"## Paired protocol ({rel})",
        "",
        f"Outcomes over {n} matched conditions: both succeed {int(t['both_succeed'])}, "
        f"both fail {int(t['both_fail'])}, {a} only {int(t['a_only'])}, {b} only "
        f"{int(t['b_only'])}; exact McNemar p = {float(t['p_value']):.4g} "
        f"(paper: p = {paper.paired_table()['p_value']}).",
        "",
        f"Paper: {paper.paired_outcomes()}.",
        "",
        "| level | controller | ours (%) | n | paper (%) |",
        "|---|---|---|---|---|",
    ]
    if n > 0:
        for name, k in ((a, int(t["both_succeed"]) + int(t["a_only"])), (b, int(t["both_succeed"]) + int(t["b_only"]))):
            lo, hi = wilson_interval(k, n)
            lines.append(
                f"| overall | {name} | {_pct(k / n, 1)} [{_pct(lo, 1)}, {_pct(hi, 1)}] | {n} | "
                f"{paper.paired_rate('overall', name) or '—'} |"
            )
    for level, rates in pr["marginal"].items():
        for name, rate in rates.items():
            try:
                shown = _pct(float(rate), 1)
            except (TypeError, ValueError):
                shown = str(rate)
            lines.append(f"| {level} | {name} | {shown} | — | {paper.paired_rate(level, name) or '—'} |")
    return lines + [""]


def _figure_links(pngs: list[Path], out_path: Path) -> list[str]:
    if not pngs:
        return []
    lines = ["## Figures", ""]
    for p in pngs:
        rel = Path(os.path.relpath(p.resolve(), out_path.parent.resolve())).as_posix()
        lines.append(f"- [{rel}]({_md_link(rel)})")
    return lines + [""]


def render(rows: list[dict], paired: list[dict], pngs: list[Path], out_path: Path, warnings: list[str]) -> str:
    groups = _group_rows(rows)
    lines = [
        "# bookrl evaluation report",
        "",
        "Success rates in percent. One result: rate [Wilson 95 % CI]; several seeds: mean ± sample SD. "
        f"Paper numbers from {paper.PAPER_DIR_REL}/ (each file names its table or figure; their physics "
        "differs; compare the shape).",
        "",
    ]
    if groups:
        lines += _results_table(groups, warnings)
        lines += _failure_table(groups)
        lines += _physics_table(groups)
    for pr in paired:
        lines += _paired_section(pr, out_path)
    lines += _figure_links(pngs, out_path)
    if warnings:
        lines += ["## Warnings", ""] + [f"- {w}" for w in warnings] + [""]
    return "\n".join(lines)


# ------------------------------------------------------------------ CLI


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m bookrl.report", description=__doc__.split("\n")[0])
    ap.add_argument("dirs", nargs="+", metavar="DIR", help="directories to search recursively")
    ap.add_argument("--out", metavar="PATH", help="markdown file to write (default: DIR/report.md of the first DIR)")
    return ap


def run(dirs: list[str], out: str | None = None) -> Path:
    paths = [Path(d) for d in dirs]
    for p in paths:
        if not p.exists():
            raise ReportError(f"directory not found: {p}")
        if not p.is_dir():
            raise ReportError(f"not a directory: {p}")
    rows, paired = load_results(paths)
    if not rows and not paired:
        raise ReportError("no summary.json, protocol_summary.json or paired.json under: " + ", ".join(str(p) for p in paths))
    out_path = Path(out) if out else paths[0] / "report.md"
    if out_path.exists() and out_path.is_dir():
        raise ReportError(f"--out is a directory: {out_path}")
    warnings: list[str] = []
    text = render(rows, paired, _find_pngs(paths), out_path, warnings)
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
        out_path.write_text(text)
    except OSError as exc:
        raise ReportError(f"cannot write {out_path}: {exc.strerror}") from None
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    return out_path


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        path = run(args.dirs, args.out)
    except ReportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
