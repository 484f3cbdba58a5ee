"""Two runs of the reproduce command (or of any protocols), rate by rate: the same protocol, bank and policy in both.

    python tools/compare_reproduce.py A_DIR B_DIR [--names A,B]

Reads every protocol_summary.json and summary.json under A_DIR and B_DIR and prints a markdown table
of each (protocol, bank, controller and checkpoint) both hold: n, the two success rates, their difference and the Wilson 95 %
half-width of A's rate. Made for two runs of the same policies on CPUs of different vector ISAs
(bookrl.numerics), whose per-episode results differ while their rates should agree within sampling error.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bookrl.analysis.stats import wilson_interval
from bookrl.cli import cli_guard
from bookrl.errors import require


def _rates(d: Path) -> dict[tuple, dict]:
    """Every run summary under d: protocol_summary.json (a protocol's runs) and summary.json (one evaluation)."""
    out, where = {}, {}
    for path in sorted(d.rglob("*summary.json")):
        data = json.loads(path.read_text())
        rows = data if path.name == "protocol_summary.json" else [data] if path.name == "summary.json" else []
        for r in rows:
            if "success_rate" not in r:
                continue
            key = (r["protocol"], r.get("bank"), _setting(r), _policy(r))
            # two runs of one key would be compared as one: say which, rather than keep either
            require(key not in out, f"two runs of {', '.join(map(str, key))} under {d}: {where.get(key)} and {path}")
            out[key], where[key] = r, path
    return out


def _setting(r: dict) -> str:
    """Robot, neighbours and control rate (the extras run one bank under several)."""
    return f"{r.get('robot', '')}, {r.get('neighbours', '')}, {r.get('control_hz', '')} Hz"


def _policy(r: dict) -> str:
    """The run's controller and checkpoint (file stem): the 10M and 30M seed-0 runs are both `residual_0`."""
    ck = r.get("checkpoint")
    return r["controller"] if not ck else f"{r['controller']} {Path(ck).stem}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--names", default="A,B")
    args = ap.parse_args(argv)
    for d in (args.a, args.b):
        require(d.is_dir(), f"{d} is not a directory (a reproduce or protocol output dir)")
    names = args.names.split(",")
    require(len(names) == 2, f"--names={args.names!r}: give two names, e.g. avx512,avx2")
    a, b = _rates(args.a), _rates(args.b)
    both = [k for k in a if k in b and a[k]["n"] == b[k]["n"]]
    require(both, f"no (protocol, bank, policy) with the same n in both {args.a} and {args.b}")
    head = f"{names[0]} (%) | {names[1]} (%) | difference (points) | 95 % half-width of {names[0]}"
    print(f"| protocol | bank | setting | controller | n | {head} |")
    print("|---|---|---|---|---|---|---|---|---|")
    outside = 0
    for k in both:
        ra, rb, n = a[k]["success_rate"], b[k]["success_rate"], a[k]["n"]
        lo, hi = wilson_interval(round(ra * n), n)
        half = 100 * (hi - lo) / 2
        diff = 100 * (rb - ra)
        outside += abs(diff) > half
        print(f"| {k[0]} | {k[1]} | {k[2]} | {k[3]} | {n} | {100 * ra:.1f} | {100 * rb:.1f} | {diff:+.1f} | {half:.1f} |")
    print(f"\n{len(both)} rates; {outside} differ by more than the half-width of {names[0]}'s 95 % interval")
    return 0


if __name__ == "__main__":
    sys.exit(cli_guard(main)())  # a BookRLError (a missing dir): one line on stderr, exit code 2
