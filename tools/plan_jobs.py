"""Write the job list of a results script for `python -m bookrl.jobs` (bookrl.joblist) and print its path.

    python tools/plan_jobs.py protocols OUT RESIDUAL_CKPTS [PPO_ONLY_CKPTS] [--headline CKPTS] [--eval-n N]
    python tools/plan_jobs.py deployment OUT DEPLOY_CKPT [PANDA_CKPT] [--experiment NAME] [--eval-n N]
    python tools/plan_jobs.py job OUT NAME MODULE [ARGS ...]        (one job, e.g. the deployment script's video)

Checkpoints: one path, or several separated by commas. Every command gets env.num_envs (--num-envs, default 64),
env.num_workers (--workers, default 1), its run dir OUT/NAME, eval.progress=false and the overrides of --extra
(split on whitespace). The list is OUT/jobs/LIST.yaml (--list, default `jobs`); tools/run_protocols.sh,
tools/deployment_results.sh and tools/reproduce.sh write theirs so.
"""

from __future__ import annotations

import argparse
import sys

from bookrl.cli import cli_guard
from bookrl.errors import require
from bookrl.joblist import (
    Job,
    check_checkpoints,
    deployment_jobs,
    plan_path,
    protocol_jobs,
    split_list,
    with_common,
    write_plan,
)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python tools/plan_jobs.py", description=__doc__.split("\n\n")[0])
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("out", help="the output dir: the commands' run dirs OUT/NAME and logs OUT/NAME.log")
    common.add_argument("--num-envs", type=int, default=64)
    common.add_argument("--workers", type=int, default=1)
    common.add_argument("--extra", default="", help="overrides added to every command (EXTRA_ARGS)")
    common.add_argument("--list", default="jobs", help="the list's name: OUT/jobs/LIST.yaml")
    sub = ap.add_subparsers(dest="kind", required=True)
    p = sub.add_parser("protocols", parents=[common], help="every protocol and the extras (tools/run_protocols.sh)")
    p.add_argument("residual")
    p.add_argument("ppo_only", nargs="?", default="")
    p.add_argument("--headline", default="", help="checkpoints run on the comparison and deployment-matched only, in 30M/")
    p.add_argument("--eval-n", type=int, default=None, help="a smoke run: the first N conditions of every bank")
    d = sub.add_parser("deployment", parents=[common], help="a deployment policy's results (tools/deployment_results.sh)")
    d.add_argument("deploy")
    d.add_argument("panda", nargs="?", default="")
    d.add_argument("--experiment", default="deployment")
    d.add_argument("--eval-n", type=int, default=None)
    j = sub.add_parser("job", parents=[common], help="one job")
    j.add_argument("name")
    j.add_argument("module")
    j.add_argument("args", nargs=argparse.REMAINDER)
    return ap


def jobs_of(a: argparse.Namespace) -> list[Job]:
    require(a.eval_n is None or a.eval_n > 0, f"--eval-n must be a positive number of conditions, got {a.eval_n}")
    if a.kind == "protocols":
        require(bool(split_list(a.residual)), "no residual checkpoint given")
        check_checkpoints(*split_list(a.residual), *split_list(a.ppo_only), *split_list(a.headline))
        return protocol_jobs(a.residual, a.ppo_only, a.headline, a.eval_n)
    check_checkpoints(a.deploy, *([a.panda] if a.panda else []))
    return deployment_jobs(a.deploy, a.panda, a.experiment, a.eval_n)


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    require(a.num_envs > 0, f"--num-envs must be a positive number of scenes, got {a.num_envs}")
    require(a.workers >= 0, f"--workers must be 0 or more, got {a.workers}")
    jobs = [Job(a.name, a.module, a.args)] if a.kind == "job" else jobs_of(a)
    path = write_plan(plan_path(a.out, a.list), a.out, with_common(jobs, a.out, a.num_envs, a.workers, a.extra))
    print(path.resolve())  # the jobs find it from wherever a launcher starts them
    return 0


if __name__ == "__main__":
    sys.exit(cli_guard(main)())  # a BookRLError: one line on stderr, exit code 2
