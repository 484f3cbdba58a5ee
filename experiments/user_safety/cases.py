"""The adversarial cases a user or a hostile input tries, each run as the user would, with its exit code and first
line. A case passes when it is refused in one line (exit 2 for a command, one BookRLError for a library call) or,
where the case is a legitimate use, when it succeeds; a traceback or a silent acceptance of a bad input fails it.

    python experiments/user_safety/cases.py [--out experiments/user_safety/results/cases.md]

The tests state the same facts one by one (tests/test_runtime_inputs.py, test_policy_identity.py, test_resume.py,
test_file_safety.py, test_cli.py); this prints them as one table.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
POL = ROOT / "policies"
RES = POL / "residual_stiff_ft2M_s2.pt"
DEP = POL / "deployment_xarm7_f508k.pt"
MARGIN = POL / "deployment_margin_xarm7_ft508k.pt"
TINY = ["train=tiny", "env.num_workers=0", "train.total_frames=256", "train.eval_n=1"]
FAST = ["eval.n=1", "env.num_envs=1", "env.num_workers=0", "eval.progress=false"]


def cli(module: str, *args, cwd=ROOT, timeout=300):
    done = subprocess.run(
        [sys.executable, "-m", module, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )
    lines = [x for x in done.stderr.splitlines() if x.startswith(("error:", "Traceback", "interrupted", "Error"))]
    tb = "Traceback" in done.stderr
    return done.returncode, (lines[0] if lines else (done.stdout.strip().splitlines() or [""])[-1]), tb


def tool(name: str, *args):
    done = subprocess.run([sys.executable, str(ROOT / "tools" / name), *map(str, args)], cwd=ROOT, capture_output=True, text=True)
    lines = [x for x in done.stderr.splitlines() if x.startswith("error:")]
    return done.returncode, (lines[0] if lines else done.stdout.strip()[-160:]), "Traceback" in done.stderr


def py(call):
    from bookrl.errors import BookRLError

    try:
        call()
    except BookRLError as err:
        return "raised", f"BookRLError: {err}", "\n" in str(err)
    except Exception as err:  # noqa: BLE001  (what the table is for: any other error is a failure)
        return "raised", f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}", True
    return "returned", "(accepted)", False


def runtime_cases():
    from scipy.spatial.transform import Rotation

    from bookrl.runtime import ResidualRuntime, RobotState

    folder = POL / "residual_stiff_ft2M_s2"
    meta = json.loads((folder / "policy_meta.json").read_text())
    grasp = np.eye(4)
    grasp[:3, :3], grasp[:3, 3] = Rotation.from_euler("x", np.pi).as_matrix(), (0.0, 0.0, -0.09)
    book = np.array([0.156, 0.034, 0.236])

    def rt():
        return ResidualRuntime.load(folder / "policy.pt", folder / "policy_meta.json")

    def state(**bad):
        T_book = np.eye(4)
        T_book[:3, 3] = (-0.12, 0.0, 0.121)
        T_tcp = T_book @ np.linalg.inv(grasp)
        kw = dict(T_book=T_book, T_tcp=T_tcp, T_slot=np.eye(4), opening=0.4, book_size=book)
        kw.update(bad)
        return kw

    def nan_pose():
        T = state()["T_book"].copy()
        T[0, 3] = math.nan
        return T

    def inf_tcp():
        T = state()["T_tcp"].copy()
        T[2, 3] = math.inf
        return T

    def step(**bad):
        return lambda: rt().step(RobotState.from_world(**state(**bad)))

    def with_meta(path, value):
        def call():
            m = json.loads(json.dumps(meta))
            node = m
            *parents, leaf = path
            for p in parents:
                node = node[p]
            if value is KeyError:
                del node[leaf]
            else:
                node[leaf] = value
            ResidualRuntime(m, rt().policy)

        return call

    return [
        ("runtime: NaN in the book pose", step(T_book=nan_pose())),
        ("runtime: NaN gripper opening", step(opening=math.nan)),
        ("runtime: inf in the TCP position", step(T_tcp=inf_tcp())),
        ("runtime: a 3x3 pose", step(T_book=np.eye(3))),
        ("runtime: a zero quaternion for the slot", step(T_slot=np.zeros(4))),
        ("runtime: opening 3.0 (past the gripper's range)", step(opening=3.0)),
        ("runtime: opening 1.7 (the xArm7's fingers spring open past 1: legitimate)", step(opening=1.7)),
        ("meta: control rate 0", with_meta(("rates", "control_hz"), 0)),
        ("meta: control rate -20", with_meta(("rates", "control_hz"), -20)),
        ("meta: action unit 1000 m", with_meta(("action", "unit_m"), [1000.0, 0.001, 0.0015])),
        ("meta: NaN release threshold", with_meta(("action", "release_threshold"), math.nan)),
        ("meta: unknown fusion", with_meta(("action", "fusion"), "sum")),
        ("meta: swapped controller mode", with_meta(("controller_mode",), "nominal")),
        ("meta: a missing key", with_meta(("rates",), KeyError)),
        (
            "runtime: policy.pt of another export",
            lambda: ResidualRuntime.load(POL / "residual_quick_s0" / "policy.pt", folder / "policy_meta.json"),
        ),
    ]


def checkpoint_cases(tmp: Path):
    import torch

    from bookrl import checkpoint as ckpt

    copy = tmp / "renamed.pt"
    shutil.copy(RES, copy)
    data = torch.load(RES, map_location="cpu", weights_only=False)
    k = next(iter(data["actor"]))
    data["actor"][k] = data["actor"][k].clone()
    data["actor"][k].view(-1)[0] += 1e-3
    changed = tmp / "changed.pt"
    torch.save(data, changed)
    flipped = tmp / "flipped.pt"
    raw = bytearray(RES.read_bytes())
    raw[len(raw) // 2] ^= 1
    flipped.write_bytes(bytes(raw))
    noactor = ckpt.load(RES)
    noactor.pop("actor")
    ckpt.save(tmp / "noactor.pt", noactor)
    return [
        ("checkpoint: a renamed copy (legitimate)", lambda: ckpt.load(copy)),
        ("checkpoint: a changed value in an unlisted copy", lambda: ckpt.load(changed)),
        ("checkpoint: a flipped byte", lambda: ckpt.load(flipped)),
        ("checkpoint: without its actor", lambda: ckpt.load(tmp / "noactor.pt")),
    ]


def command_cases(tmp: Path):
    run = tmp / "run"
    yield "train: a tiny run (legitimate)", cli("bookrl.train", "+experiment=residual", *TINY, f"hydra.run.dir={run}")
    last = run / "checkpoints" / "last.pt"
    for label, override in [
        ("robot", "robot=xarm7"),
        ("rate", "env.control_hz=20"),
        ("clearance", "env.clearance_mm=2"),
        ("seed", "seed=7"),
    ]:
        yield (
            f"resume: another {label}",
            cli("bookrl.train", "+experiment=residual", *TINY, override, f"resume={last}", f"hydra.run.dir={tmp / label}"),
        )
    yield (
        "resume: more frames (legitimate)",
        cli(
            "bookrl.train", "+experiment=residual", *TINY[:-2], "train.total_frames=512", "train.eval_n=1", f"hydra.run.dir={run}"
        ),
    )
    ev = ["bookrl.evaluate"]
    yield (
        "evaluate: xArm7 20 Hz policy on the Panda",
        cli(
            *ev,
            "+experiment=residual",
            "env.observation.book_pose=from_tcp",
            "env.control.forward_gate=true",
            f"checkpoint={DEP}",
            *FAST,
        ),
    )
    yield (
        "evaluate: the same, transfer=[robot.name,env.control_hz]",
        cli(
            *ev,
            "+experiment=residual",
            "env.observation.book_pose=from_tcp",
            "env.control.forward_gate=true",
            f"checkpoint={DEP}",
            "transfer=[robot.name,env.control_hz]",
            *FAST,
            f"hydra.run.dir={tmp / 'transfer'}",
        ),
    )
    yield "evaluate: margin policy without its settle time", cli(*ev, "+experiment=deployment", f"checkpoint={MARGIN}", *FAST)
    yield "evaluate: checkpoint with +experiment=nominal", cli(*ev, "+experiment=nominal", f"checkpoint={RES}", *FAST)
    yield "evaluate: checkpoint with no experiment", cli(*ev, f"checkpoint={RES}", *FAST)
    yield "evaluate: ${...} that does not resolve", cli(*ev, "+experiment=nominal", "eval.n=${nothing.here}", *FAST[1:])
    yield "evaluate: train=tiny,quick without -m", cli(*ev, "+experiment=nominal", "train=tiny,quick")
    yield "evaluate -m: the third job's bad eval.n", cli(*ev, "-m", "+experiment=nominal", "eval.n=1,2,100000")
    yield (
        "evaluate: unknown engine keyword, in-process scenes",
        cli(*ev, "+experiment=nominal", "+env.contact.engine.fooBar=1", *FAST),
    )
    yield (
        "evaluate: zero-thickness book range",
        cli(*ev, "+experiment=nominal", "eval.bank=sampled", "env.book.ranges.thickness_m=[0,0.02]", *FAST),
    )
    yield (
        "evaluate: zero-density book range",
        cli(*ev, "+experiment=nominal", "eval.bank=sampled", "env.book.ranges.density_kg_m3=[0,500]", *FAST),
    )
    yield "evaluate: action unit 1 m per step", cli(*ev, "+experiment=nominal", "env.control.unit_m=[1.0,0.001,0.0015]", *FAST)
    yield (
        "rollout: a condition id past the bank",
        cli(
            "bookrl.rollout",
            "+experiment=nominal",
            "eval.bank=controller_3mm",
            "eval.n=2",
            "rollout.ids=[5]",
            "env.num_workers=0",
        ),
    )
    yield (
        "export: into a shipped policy's folder",
        cli("bookrl.export", "+experiment=residual", f"checkpoint={RES}", f"export.out={POL / 'residual_quick_s0'}"),
    )
    yield (
        "export: the xArm7 policy as a Panda one",
        cli(
            "bookrl.export",
            "+experiment=residual",
            f"checkpoint={DEP}",
            "env.observation.book_pose=from_tcp",
            "env.control.forward_gate=true",
            f"export.out={tmp / 'exp'}",
        ),
    )
    yield "ship: under an existing name", tool("ship_policy.py", str(run), "residual_quick_s0")
    yield "ship: a name that leaves policies/", tool("ship_policy.py", str(run), "../x")
    yield "ship: an empty name", tool("ship_policy.py", str(run), "")
    yield "park: into another run's folder", tool("park_run.py", "park", str(run), "runs/residual_stiff_ft_s0")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "experiments" / "user_safety" / "results" / "cases.md"))
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="cases_") as d:
        tmp = Path(d)
        for name, call in runtime_cases() + checkpoint_cases(tmp):
            rows.append((name, *py(call)))
            print(rows[-1], flush=True)
        for name, result in command_cases(tmp):
            rows.append((name, *result))
            print(rows[-1], flush=True)
    lines = ["| case | exit | first line | traceback |", "|---|---|---|---|"]
    for name, code, first, tb in rows:
        shown = first.replace("|", "\\|").replace(str(ROOT) + "/", "").replace(d, "TMP")
        lines.append(f"| {name} | {code} | {shown[:220]} | {'yes' if tb else 'no'} |")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"{len(rows)} cases, {sum(1 for r in rows if r[3])} with a traceback: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
