"""Job lists: the protocol commands a results script runs, one job each, written to a file for `python -m bookrl.jobs`.

A job is a name, a module and its overrides: `python -m MODULE ARGS`, its run dir OUT/NAME and its log OUT/NAME.log
(bookrl.jobrunner runs it). A job list file (YAML) holds `out` (OUT), `cwd` (where the commands run: relative
paths in them are relative to it) and `jobs`, in the order they start: longest first, so that the lanes stay full.

- protocol_jobs: every protocol of the paper and the extras beyond it (tools/run_protocols.sh);
- deployment_jobs: a deployment policy's banks, transfer and paired protocol (tools/deployment_results.sh);
- with_common: the overrides every command gets (scene count and workers, run dir, no progress bar, EXTRA_ARGS).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml

from bookrl.analysis.labels import PROTOCOLS
from bookrl.errors import BookRLError, require

PLAN_DIR = "jobs"  # OUT/jobs/: the job list files and Hydra's record of the multirun


@dataclass(frozen=True)
class Job:
    name: str
    module: str
    args: list[str] = field(default_factory=list)


def split_list(text: str | None) -> list[str]:
    """'a,b' -> ['a', 'b'] (the scripts' comma-separated checkpoints; '' or None -> [])."""
    return [s for s in (text or "").split(",") if s]


def check_checkpoints(*paths: str) -> None:
    for ck in paths:
        require(os.path.isfile(ck), f"checkpoint not found: {ck}")


def _controller(ck: str | None) -> list[str]:
    return ["+experiment=residual", f"checkpoint={ck}"] if ck else ["+experiment=nominal"]


def _tag(ck: str | None) -> str:
    return f"residual_{os.path.basename(ck).removesuffix('.pt')}" if ck else "nominal"


def protocol_jobs(residual: str, ppo_only: str = "", headline: str = "", eval_n: int | None = None) -> list[Job]:
    """Every protocol for the comma-separated residual (and ppo_only) checkpoints, then the extras, longest first.

    The paper's protocols (bookrl.analysis.labels.PROTOCOLS), one run dir each; beyond the paper, the movable
    neighbours, book variation (books_3mm) and the xArm7 (first 200 conditions) for the nominal once and each
    residual seed in its own run dir; with `headline`, the comparison and deployment-matched protocols for those
    checkpoints alone in 30M/. eval_n (a smoke run): the first eval_n conditions of every bank instead.
    """
    pn = [f"protocol.n={eval_n}"] if eval_n else []
    bn = [f"eval.n={eval_n}"] if eval_n else []
    n200 = eval_n or 200
    ppo = [f"protocol.ppo_only=[{ppo_only}]"] if ppo_only else []
    res = f"protocol.residual=[{residual}]"
    jobs = [Job(name, "bookrl.protocol", [f"+protocol={name}", res, *ppo, *pn]) for name in PROTOCOLS]
    cks = [None, *split_list(residual)]
    bank200 = ["eval.bank=controller_3mm", f"eval.n={n200}"]
    jobs += [Job(f"dynamic_{_tag(ck)}", "bookrl.evaluate", [*_controller(ck), *bank200, "env.neighbours=dynamic"]) for ck in cks]
    if headline:
        runs = f"protocol.runs=[{{controller:residual,checkpoints:[{headline}]}}]"
        for name in ("controller_comparison", "deployment_matched"):
            jobs.append(Job(f"30M/{name}", "bookrl.protocol", [f"+protocol={name}", runs, *pn]))
    for ck in cks:
        jobs.append(Job(f"books_{_tag(ck)}", "bookrl.evaluate", [*_controller(ck), "eval.bank=books_3mm", *bn]))
        xarm7 = [*bank200, "robot=xarm7", "transfer=[robot.name]"]
        jobs.append(Job(f"xarm7_{_tag(ck)}", "bookrl.evaluate", [*_controller(ck), *xarm7]))
    return jobs


DEPLOY_BANKS = ("deploy_xarm7_3mm", "deploy_xarm7_3p84mm")


def deployment_jobs(deploy: str, panda: str = "", experiment: str = "deployment", eval_n: int | None = None) -> list[Job]:
    """A deployment policy and the nominal on the deployment banks (and deploy_xarm7_3mm with fixed neighbours), the
    Panda policy `panda` transferred (skipped when empty), and the paired protocol with drawn slot errors."""
    x = f"+experiment={experiment}"
    en = [f"eval.n={eval_n}"] if eval_n else []
    who = {"nominal": ["controller=nominal"], "deployment": [f"checkpoint={deploy}"]}
    jobs = [Job(f"{c}_{bank}", "bookrl.evaluate", [x, *who[c], f"eval.bank={bank}", *en]) for bank in DEPLOY_BANKS for c in who]
    static = ["eval.bank=deploy_xarm7_3mm", "env.neighbours=static", *en]
    jobs += [Job(f"{c}_deploy_xarm7_3mm_static", "bookrl.evaluate", [x, *who[c], *static]) for c in who]
    if panda:  # trained with the simulator's book pose: evaluated with it
        args = ["env.observation.book_pose=true", f"checkpoint={panda}", "eval.bank=deploy_xarm7_3mm"]
        jobs.append(Job("panda_deploy_xarm7_3mm", "bookrl.evaluate", [x, *args, "transfer=[robot.name,env.control_hz]", *en]))
    paired = ["+protocol=paired", "protocol.slot_error=drawn", "protocol.shared_layout=false", f"protocol.residual=[{deploy}]"]
    jobs.append(Job("paired", "bookrl.protocol", [x, *paired, *([f"protocol.n={eval_n}"] if eval_n else [])]))
    return jobs


def with_common(jobs: list[Job], out: str, num_envs: int, workers: int, extra_args: str = "") -> list[Job]:
    """Each job with the overrides every command gets: env.num_envs, env.num_workers, its run dir OUT/NAME, no progress
    bar, then EXTRA_ARGS (split on whitespace, as the shell splits it)."""
    common = [f"env.num_envs={num_envs}", f"env.num_workers={workers}"]
    tail = ["eval.progress=false", *extra_args.split()]
    return [Job(j.name, j.module, [*j.args, *common, f"hydra.run.dir={out}/{j.name}", *tail]) for j in jobs]


def plan_path(out: str | Path, name: str = "jobs") -> Path:
    return Path(out) / PLAN_DIR / f"{name}.yaml"


def write_plan(path: Path, out: str, jobs: list[Job], cwd: str | None = None) -> Path:
    names = [j.name for j in jobs]
    require(len(set(names)) == len(names), f"job names repeat: {sorted({n for n in names if names.count(n) > 1})}")
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"out": str(out), "cwd": cwd or os.getcwd(), "jobs": [asdict(j) for j in jobs]}
    path.write_text(yaml.safe_dump(doc, sort_keys=False, width=1000))
    return path


@dataclass(frozen=True)
class Plan:
    path: Path
    out: Path  # resolved against cwd
    cwd: str
    jobs: list[Job]

    def job(self, name: str) -> Job:
        for j in self.jobs:
            if j.name == name:
                return j
        raise BookRLError(f"no job {name!r} in {self.path} (its jobs: {', '.join(j.name for j in self.jobs)})")


def load_plan(path: str | Path) -> Plan:
    path = Path(path)
    require(path.is_file(), f"{path}: no such job list (tools/plan_jobs.py writes one)")
    try:
        doc = yaml.safe_load(path.read_text())
        jobs = [Job(str(j["name"]), str(j["module"]), [str(a) for a in j.get("args") or []]) for j in doc["jobs"]]
        cwd, out = str(doc["cwd"]), Path(doc["out"])
    except (yaml.YAMLError, KeyError, TypeError) as err:
        raise BookRLError(f"{path}: not a job list (out, cwd, jobs [name, module, args]): {err}") from None
    return Plan(path, out if out.is_absolute() else Path(cwd) / out, cwd, jobs)


def sweep_of(names: list[str]) -> str:
    """Hydra's sweep of these names, each quoted (a name may hold a space or a comma)."""
    return ",".join("'" + n.replace("'", "\\'") + "'" for n in names)
