"""The whole report: its sections in order (render), and the command's work (run): read the directories,
render, write the file, print the warnings."""

from __future__ import annotations

import sys
from pathlib import Path

from bookrl.analysis import paper
from bookrl.reporting.groups import group_rows
from bookrl.reporting.sections import failure_table, figure_links, paired_section, physics_table, results_table
from bookrl.reporting.summaries import ReportError, find_pngs, load_results


def render(rows: list[dict], paired: list[dict], pngs: list[Path], out_path: Path, warnings: list[str]) -> str:
    groups = group_rows(rows)
    lines = [
        "# bookrl evaluation report",
        "",
        "Success rates in percent. One result: rate [Wilson 95 % CI]; several seeds: mean ± sample SD. "
        f"Paper numbers from {paper.PAPER_DIR_REL}/ (each file names its table or figure; their physics "
        "differs; compare the shape).",
        "",
    ]
    if groups:
        lines += results_table(groups, warnings)
        lines += failure_table(groups)
        lines += physics_table(groups)
    for pr in paired:
        lines += paired_section(pr, out_path)
    lines += figure_links(pngs, out_path)
    if warnings:
        lines += ["## Warnings", ""] + [f"- {w}" for w in warnings] + [""]
    return "\n".join(lines)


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
    text = render(rows, paired, find_pngs(paths), out_path, warnings)
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
        out_path.write_text(text)
    except OSError as exc:
        raise ReportError(f"cannot write {out_path}: {exc.strerror}") from None
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    return out_path
