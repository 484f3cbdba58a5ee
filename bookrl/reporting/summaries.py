"""The report's inputs: every summary file under the given directories, each checked (ReportError names the file,
the entry and the key at fault)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from bookrl.analysis.stats import wilson_interval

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


def find_pngs(dirs: list[Path]) -> list[Path]:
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
