"""The paper's numbers, read from conf/protocol/paper/<protocol>.yaml: the one place they are kept.

Used by the report (the paper column), the protocol figures (paper markers) and the paired table.
Those files are data, not Hydra options: nothing composes them. Each names its `source` (table or
figure of the paper). Success rates are in percent and quoted as the paper prints them (strings keep
its digits: "27.10", "0"); "M ± S" is mean ± sample SD over the paper's 3 training seeds and "~98" a
value the paper gives only approximately; `percent` turns a quote into the number a figure draws.

Bank protocols (one file each): `matched_on` names the summary field a point is matched on
(clearance_mm or perturbation_scale), `points` lists {x, <controller>: quote} with x the sweep value
of that point in conf/protocol/<protocol>.yaml. The paired protocol: `controller_a` / `controller_b`
(the table's A and B), `table` (both_succeed, both_fail, a_only, b_only, n, p_value) and `rates`
({level or "overall": {controller: quote}}).
"""

from __future__ import annotations

import functools
import math

import yaml

from bookrl.analysis.labels import PROTOCOLS
from bookrl.robot import REPO_ROOT

PAPER_DIR = REPO_ROOT / "conf" / "protocol" / "paper"
PAPER_DIR_REL = PAPER_DIR.relative_to(REPO_ROOT).as_posix()  # as the report names it
# Sweep values (mm, or x the training perturbation range) this close are the same point.
MATCH_ABS_TOL = 1e-6


@functools.cache
def numbers(protocol: str) -> dict:
    """The paper's numbers for one protocol as plain data ({} for a name that is not a protocol's)."""
    path = PAPER_DIR / f"{protocol}.yaml"
    if protocol not in PROTOCOLS or not path.is_file():
        return {}
    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh) or {}


def percent(quote: str) -> float:
    """The number of a quoted value: "93.28 ± 2.25" -> 93.28, "~98" -> 98.0, "0" -> 0.0."""
    return float(str(quote).split("±")[0].strip().lstrip("~"))


def point_quotes(protocol: str, x: float) -> dict[str, str]:
    """{controller: quote} of the paper at sweep value x of a bank protocol ({} where it gives none)."""
    for pt in numbers(protocol).get("points") or []:
        if math.isclose(float(pt["x"]), float(x), abs_tol=MATCH_ABS_TOL):
            return {k: str(v) for k, v in pt.items() if k != "x" and v is not None}
    return {}


def point_percents(protocol: str, x: float) -> dict[str, float]:
    """{controller: percent} at sweep value x: the paper markers of the protocol figures."""
    return {c: percent(q) for c, q in point_quotes(protocol, x).items()}


def summary_quote(protocol: str, controller: str, clearance_mm: float, perturbation_scale: float) -> str:
    """The paper's value for one summary (matched on the protocol's `matched_on` field), or ""."""
    field = numbers(protocol).get("matched_on")
    if field is None:
        return ""
    at = {"clearance_mm": clearance_mm, "perturbation_scale": perturbation_scale}[field]
    return point_quotes(protocol, at).get(controller, "")


def paired_table() -> dict:
    """The paper's paired 2x2 table: both_succeed, both_fail, a_only, b_only, n, p_value (quoted)."""
    return dict(numbers("paired")["table"])


def paired_rate(level: str, controller: str) -> str | None:
    """The paper's marginal rate (quote, percent) of a controller at a level or "overall"; None if absent."""
    rates = numbers("paired").get("rates") or {}
    value = (rates.get(str(level).lower()) or {}).get(str(controller).lower())
    return None if value is None else str(value)


def paired_outcomes() -> str:
    """The paper's paired table in words, e.g. "both 6, neither 9, nominal-only 2, residual-only 13; ..."."""
    p = numbers("paired")
    t = p["table"]
    return (
        f"both {t['both_succeed']}, neither {t['both_fail']}, {p['controller_a']}-only {t['a_only']}, "
        f"{p['controller_b']}-only {t['b_only']}; McNemar p = {t['p_value']} (n = {t['n']})"
    )
