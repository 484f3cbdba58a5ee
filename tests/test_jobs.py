"""The results scripts' job lists (bookrl.joblist, tools/plan_jobs.py) and how `python -m bookrl.jobs` runs them.

The lists are compared with the commands the scripts ran before, through bash lanes (tests/data/
bash_lane_commands.json, recorded from them); the runs use a fake command (a sleep and a summary) through
Hydra's joblib launcher, the one the scripts use. The scripts' real end-to-end runs are tests/test_protocol.py's.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bookrl.joblist import Job, load_plan, plan_path, sweep_of, with_common, write_plan
from bookrl.robot import REPO_ROOT

CASES = json.loads((REPO_ROOT / "tests" / "data" / "bash_lane_commands.json").read_text())["cases"]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])}

# A `python` that records what the scripts hand to the commands and to the job runner, and runs the rest (the planner)
FAKE_PYTHON = """#!/usr/bin/env bash
if [ "$1" = "-m" ] || [ "$1" = "tools/first_rows.py" ] || [ "$1" = "-" ]; then
    {real} -c 'import json, os, sys; open(os.environ["CALLS"], "a").write(json.dumps(sys.argv[1:]) + "\\n")' "$@"
    [ "$1" = "-" ] && echo "${{VIDEO_ID:-}}"   # the deployment script's pick of the video's condition
    exit 0
fi
exec {real} "$@"
"""


def _script_calls(tmp_path, script: str, argv: list[str], env: dict) -> list[list[str]]:
    """Run tools/SCRIPT with the recording python first on PATH; every call it recorded, in order."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "python").write_text(FAKE_PYTHON.format(real=sys.executable))
    (bin_dir / "python").chmod(0o755)
    calls = tmp_path / "calls.jsonl"
    env = {**ENV, **env, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}", "CALLS": str(calls)}
    res = subprocess.run(["bash", str(REPO_ROOT / "tools" / script), *argv], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    return [json.loads(line) for line in calls.read_text().splitlines()]


def _commands(plan, out: Path, recorded_out: str) -> list[list[str]]:
    """The plan's commands as the recording wrote them: `-m MODULE ARGS`, OUT named as it was then."""
    return [["-m", j.module, *(a.replace(str(out), recorded_out) for a in j.args)] for j in plan.jobs]


@pytest.mark.parametrize("case", CASES, ids=[f"{c['script']}:{c['argv'][-1]}" for c in CASES])
def test_the_scripts_job_lists_are_the_commands_their_bash_lanes_ran_in_their_order(tmp_path, case):
    out = tmp_path / "out"
    calls = _script_calls(tmp_path, case["script"], [*case["argv"][:-1], str(out)], case["env"])
    runner = [c for c in calls if c[:2] == ["-m", "bookrl.jobs"]][0]
    lanes = case["env"].get("LANES", "2")
    assert runner == [
        "-m",
        "bookrl.jobs",
        "-m",
        f"plan={plan_path(out).resolve()}",
        "hydra/launcher=joblib",
        f"hydra.launcher.n_jobs={lanes}",
    ]
    assert _commands(load_plan(plan_path(out)), out, case["argv"][-1]) == case["commands"]
    assert calls.index(runner) == 0  # what reads the commands' outputs comes after every job has ended


def test_the_reproduce_command_hands_the_same_jobs_to_the_runner_and_then_makes_the_report(tmp_path):
    case = CASES[0]  # two residual seeds, ppo_only and the 30M headline policy on the soft model: reproduce's set
    env = {"RESIDUAL": "residual_ppo10M_s0,residual_ppo10M_s1", "PPO_ONLY": "ppo_only_ppo10M_s0"}
    env |= {"RESIDUAL_30M": "residual_ppo30M_s0", "EVAL_N": "2", "NUM_ENVS": "2", "LANES": "1"}
    out = tmp_path / "out"
    calls = _script_calls(tmp_path, "reproduce.sh", [str(out)], env)
    assert _commands(load_plan(plan_path(out)), out, case["argv"][-1]) == case["commands"]
    assert [c[:2] for c in calls][-1] == ["-m", "bookrl.report"]


def test_the_deployment_video_is_one_job_of_its_own_list_run_after_the_others(tmp_path):
    out = tmp_path / "out"
    args = ["policies/deployment_xarm7_f508k.pt", "", str(out)]
    calls = _script_calls(tmp_path, "deployment_results.sh", args, {"VIDEO_ID": "15", "NUM_ENVS": "2", "EXTRA_ARGS": "k=v"})
    runs = [c for c in calls if c[:2] == ["-m", "bookrl.jobs"]]
    assert runs[1] == ["-m", "bookrl.jobs", f"plan={plan_path(out, 'video').resolve()}", "job=video"]  # here, one job
    (video,) = load_plan(plan_path(out, "video")).jobs
    rollout = ["+experiment=deployment", "checkpoint=policies/deployment_xarm7_f508k.pt", "eval.bank=deploy_xarm7_3mm"]
    rollout += ["rollout.ids=[15]", "rollout.side_by_side=true", "env.num_envs=2", "env.num_workers=1"]
    assert (video.name, video.module) == ("video", "bookrl.rollout")
    assert video.args == [*rollout, f"hydra.run.dir={out}/video", "eval.progress=false", "k=v"]
    assert [c[:2] for c in calls][-1] == ["-m", "bookrl.report"]


def test_a_cluster_launcher_replaces_the_local_one_and_the_workers_follow_the_lanes(tmp_path):
    launcher = "hydra/launcher=submitit_slurm hydra.launcher.partition=cpu"
    calls = _script_calls(
        tmp_path, "run_protocols.sh", ["policies/residual_quick_s0.pt", "", str(tmp_path / "out")], {"LAUNCHER": launcher}
    )
    assert [c for c in calls if c[:2] == ["-m", "bookrl.jobs"]][0][4:] == launcher.split()
    assert {a for j in load_plan(plan_path(tmp_path / "out")).jobs for a in j.args if "num_workers" in a} == {"env.num_workers=1"}


# ------------------------------------------------------------------ the job list file


def test_a_job_list_round_trips_and_names_each_job_once(tmp_path):
    jobs = with_common([Job("a", "m", ["x=1"]), Job("30M/b", "m", [])], "out", 4, 1, "env=soft  k=v")
    assert jobs[1].args == [
        "env.num_envs=4",
        "env.num_workers=1",
        "hydra.run.dir=out/30M/b",
        "eval.progress=false",
        "env=soft",
        "k=v",
    ]
    path = write_plan(plan_path(tmp_path), "out", jobs, cwd=str(tmp_path))
    plan = load_plan(path)
    assert (plan.jobs, plan.out, plan.cwd) == (jobs, tmp_path / "out", str(tmp_path))
    from bookrl.errors import BookRLError

    with pytest.raises(BookRLError, match="job names repeat"):
        write_plan(path, "out", [Job("a", "m"), Job("a", "m")])
    with pytest.raises(BookRLError, match="no job 'c' in .* a, 30M/b"):
        plan.job("c")
    (tmp_path / "bad.yaml").write_text("jobs: 3\n")
    with pytest.raises(BookRLError, match="not a job list"):
        load_plan(tmp_path / "bad.yaml")


def test_the_sweep_of_names_is_each_name_back_whatever_it_holds():
    from hydra.core.override_parser.overrides_parser import OverridesParser

    names = ["controller_comparison", "30M/deployment_matched", "a b", "c,d", "it's"]
    parser = OverridesParser.create()
    swept = [
        parser.parse_override(f"job={v}").value() for v in parser.parse_override(f"job={sweep_of(names)}").sweep_string_iterator()
    ]
    assert swept == names


# ------------------------------------------------------------------ running a job list

FAKE_COMMAND = """
import json, os, sys, time
args = dict(a.split("=", 1) for a in sys.argv[1:])
os.makedirs(args["hydra.run.dir"], exist_ok=True)
with open(os.environ["LANE_LOG"], "a") as f:
    f.write(f"start {args['name']} {time.time()}\\n")
time.sleep(float(args.get("sleep", "0.5")))
with open(os.path.join(args["hydra.run.dir"], "summary.json"), "w") as f:
    json.dump({"name": args["name"]}, f)
with open(os.environ["LANE_LOG"], "a") as f:
    f.write(f"end {args['name']} {time.time()}\\n")
print("working")
print(json.dumps({"name": args["name"]}))
if "fail" in args:
    print("error: something broke", file=sys.stderr)
sys.exit(int(args.get("fail", "0")))
"""


def _run_list(tmp_path, jobs: list[Job], *hydra_args: str):
    """The jobs (each `fake_command name=NAME ...`) as a job list of OUT=tmp/out, run by python -m bookrl.jobs -m;
    (result, [(event, name, time)], plan path)."""
    (tmp_path / "fake_command.py").write_text(FAKE_COMMAND)
    jobs = with_common([Job(j.name, "fake_command", [f"name={j.name}", *j.args]) for j in jobs], "out", 1, 1)
    path = write_plan(plan_path(tmp_path / "out"), "out", jobs, cwd=str(tmp_path))
    log = tmp_path / "lanes.log"
    cmd = [sys.executable, "-m", "bookrl.jobs", "-m", f"plan={path}", *hydra_args]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=REPO_ROOT, env={**ENV, "LANE_LOG": str(log)})
    events = [(e, n, float(t)) for e, n, t in (line.split() for line in log.read_text().splitlines())] if log.exists() else []
    return res, events, path


def _most_at_once(events) -> int:
    running = most = 0
    for ev in sorted(events, key=lambda e: (e[2], e[0] == "start")):
        running += 1 if ev[0] == "start" else -1
        most = max(most, running)
    return most


NAMES = ["controller_comparison", "30M/deployment_matched", "books_nominal", "xarm7_nominal", "paired"]


@pytest.mark.slow
def test_jobs_run_through_joblib_two_at_a_time_longest_first_into_the_scripts_layout(tmp_path):
    res, events, path = _run_list(tmp_path, [Job(n, "") for n in NAMES], "hydra/launcher=joblib", "hydra.launcher.n_jobs=2")
    assert res.returncode == 0, res.stderr
    assert _most_at_once(events) == 2
    started = [n for e, n, _ in sorted(events, key=lambda e: e[2]) if e == "start"]
    assert sorted(started) == sorted(NAMES)
    assert all(abs(started.index(n) - k) <= 1 for k, n in enumerate(NAMES))  # in the list's order, two side by side
    out = tmp_path / "out"
    files = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    want = {f"{n}.log" for n in NAMES} | {f"{n}/summary.json" for n in NAMES}
    assert files == want | {"jobs/jobs.yaml", "jobs/multirun.yaml"}  # Hydra's record beside the list, nothing else
    for n in NAMES:  # each command's own output, whole, in its log; its last line on the runner's stdout
        assert (out / f"{n}.log").read_text() == f'working\n{{"name": "{n}"}}\n'
        assert any(line.startswith(f"{n}: ") and line.endswith(f'  {{"name": "{n}"}}') for line in res.stdout.splitlines())
    assert res.stderr == "" and path.with_suffix(".failed").exists() is False


@pytest.mark.slow
def test_one_lane_runs_the_jobs_one_after_the_other_in_the_lists_order(tmp_path):
    res, events, _ = _run_list(tmp_path, [Job(n, "", ["sleep=0.1"]) for n in NAMES], "hydra.launcher.n_jobs=1")
    assert res.returncode == 0, res.stderr
    assert [n for e, n, _ in sorted(events, key=lambda e: e[2]) if e == "start"] == NAMES and _most_at_once(events) == 1


@pytest.mark.slow
def test_a_failing_job_is_one_line_naming_it_and_its_log_it_stops_the_running_one_and_starts_nothing_after(tmp_path):
    jobs = [Job("long", "", ["sleep=60"]), Job("30M/bad", "", ["fail=3"]), Job("after", ""), Job("later", "")]
    res, events, path = _run_list(tmp_path, jobs, "hydra.launcher.n_jobs=2")
    assert res.returncode == 1
    log = tmp_path / "out" / "30M" / "bad.log"
    assert res.stderr.splitlines() == [f"error: 30M/bad failed (exit 3), see {log}: error: something broke"]
    assert {n for e, n, _ in events if e == "start"} == {"long", "30M/bad"}  # nothing started after the failure
    assert ("end", "long") not in {(e, n) for e, n, _ in events}  # the running one was stopped, not waited for
    assert "Traceback" not in res.stdout + res.stderr and path.with_suffix(".failed").is_file()


def test_a_missing_list_or_job_is_one_line_and_exit_code_2(tmp_path):
    path = write_plan(plan_path(tmp_path), "out", [Job("a", "m")], cwd=str(tmp_path))
    for args, want in (
        (["-m", f"plan={tmp_path / 'none.yaml'}"], f"error: {tmp_path / 'none.yaml'}: no such job list"),
        ([f"plan={path}", "job=b"], f"error: no job 'b' in {path} (its jobs: a)"),
        ([f"plan={path}"], "error: give job="),
        (["-m"], "error: give plan="),
    ):
        res = subprocess.run([sys.executable, "-m", "bookrl.jobs", *args], capture_output=True, text=True, cwd=REPO_ROOT, env=ENV)
        assert res.returncode == 2 and res.stderr.splitlines() == [res.stderr.strip()], (args, res.stderr)
        assert res.stderr.startswith(want), (args, res.stderr)
