"""Evaluation protocols, the paired study and rollout videos, end to end at tiny sizes.

One tiny residual checkpoint is trained per module (the train command, ~15 s); every protocol then
runs from its one command on 1-2 conditions with 1 s episodes, in-process where the command adds
nothing (Hydra composition of the same config) and as a subprocess where it does (the last-line
JSON, a Hydra multirun with its sweep collector, the rollout command's own config composition).
"""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bookrl.robot import REPO_ROOT
from tests.conftest import make_cfg

FAST = ["env.num_workers=0", "env.num_envs=2", "env.episode_s=1.0", "eval.progress=false"]
# the scripts' `python tools/NAME.py` finds bookrl from the repository root, however bookrl is installed
SCRIPT_ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(REPO_ROOT), os.environ.get("PYTHONPATH")) if p)}


def run_cmd(args, timeout=180):
    proc = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout, cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def last_json(proc):
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("ckpt")
    proc = run_cmd(
        [
            "bookrl.train",
            "+experiment=residual",
            "train=tiny",
            "env.num_workers=0",
            "train.total_frames=128",
            "train.eval_n=1",
            "env.episode_s=1.0",
            f"hydra.run.dir={run_dir}",
        ]
    )
    path = Path(proc.stdout.strip().splitlines()[-1])
    assert path.is_file()
    return str(path)


# ------------------------------------------------------------------ bank protocols


@pytest.mark.slow
def test_controller_comparison_writes_one_summary_per_controller_and_seed_that_the_report_reads(ckpt, tmp_path):
    proc = run_cmd(
        [
            "bookrl.protocol",
            "+protocol=controller_comparison",
            "protocol.n=2",
            *FAST,
            f"protocol.residual=[{ckpt},{ckpt}]",
            f"hydra.run.dir={tmp_path}",
        ]
    )
    out = last_json(proc)
    assert "ppo_only" in proc.stderr and "skipped" in proc.stderr  # no ppo_only checkpoints given
    summaries = json.loads((tmp_path / "protocol_summary.json").read_text())
    assert [s["controller"] for s in summaries] == ["nominal", "residual", "residual"]
    for s in summaries:
        for key in (
            "protocol",
            "controller",
            "robot",
            "bank",
            "n",
            "clearance_mm",
            "perturbation_scale",
            "success_rate",
            "ci_low",
            "ci_high",
            "seed",
            "checkpoint",
            "failures",
            "wall_s",
        ):
            assert key in s, key
        assert s["protocol"] == "controller_comparison" and s["n"] == 2 and s["bank"] == "controller_3mm"
        assert 0.0 <= s["ci_low"] <= s["success_rate"] <= s["ci_high"] <= 1.0
        assert Path(s["results_path"]).is_file()
    agg = {a["controller"]: a for a in out["aggregate"]}
    assert agg["residual"]["n_seeds"] == 2 and agg["nominal"]["n_seeds"] == 1
    assert (tmp_path / "controller_comparison.png").is_file()
    # The report reads what the protocol writes.
    from bookrl.reporting.document import run as report_run

    assert "controller_comparison" in report_run([str(tmp_path)]).read_text()


def _in_process(tmp_path, *overrides):
    from bookrl.protocol import run_protocol

    cfg = make_cfg(*overrides, *FAST)
    return run_protocol(cfg, tmp_path)


@pytest.mark.slow
def test_robustness_perturbation_one_command_loops_all_points(ckpt, tmp_path):
    out = _in_process(tmp_path, "+protocol=robustness_perturbation", "protocol.n=1", f"protocol.residual=[{ckpt}]")
    summaries = json.loads((tmp_path / "protocol_summary.json").read_text())
    assert sorted({s["perturbation_scale"] for s in summaries}) == [0.0, 0.5, 1.0, 1.5]
    assert len(summaries) == 8 and out["figures"] and Path(out["figures"][0]).is_file()
    # Per point, every controller saw the same frozen bank.
    for bank in {s["bank"] for s in summaries}:
        assert sorted(s["controller"] for s in summaries if s["bank"] == bank) == ["nominal", "residual"]


@pytest.mark.slow
def test_robustness_clearance_multirun_runs_one_job_per_point_and_collects_them(ckpt, tmp_path):
    proc = run_cmd(
        [
            "bookrl.protocol",
            "-m",
            "+protocol=robustness_clearance",
            "protocol.point=1,5",
            "protocol.n=1",
            *FAST,
            f"protocol.residual=[{ckpt}]",
            f"hydra.sweep.dir={tmp_path}",
        ]
    )
    out = last_json(proc)  # the sweep collector's summary after all jobs
    assert out["out_dir"] == str(tmp_path) and out["runs"] == 4
    assert {a["point"] for a in out["aggregate"]} == {1.0, 5.0}
    assert (tmp_path / "robustness_clearance.png").is_file()
    jobs = sorted(tmp_path.glob("*/protocol_summary.json"))
    assert len(jobs) == 2


def test_bad_sweep_point_is_one_line_error(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "bookrl.protocol",
        "+protocol=robustness_clearance",
        "protocol.point=7",
        *FAST,
        f"hydra.run.dir={tmp_path}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=REPO_ROOT)
    assert proc.returncode == 2 and "protocol.point=7" in proc.stderr and "Traceback" not in proc.stderr


def test_deployment_matched_runs_nominal_and_residual_on_the_3p84mm_bank(ckpt, tmp_path):
    out = _in_process(tmp_path, "+protocol=deployment_matched", "protocol.n=1", f"protocol.residual=[{ckpt}]")
    assert [a["controller"] for a in out["aggregate"]] == ["nominal", "residual"]
    assert all(a["bank"] == "deploy_3p84mm" for a in out["aggregate"])
    assert (tmp_path / "deployment_matched.png").is_file()


@pytest.mark.slow
def test_first_rows_of_a_protocol_run_are_what_an_evaluation_of_those_rows_gives(ckpt, tmp_path):
    from bookrl.evaluation import SETTING_KEYS, evaluate, first_rows_summary, setting

    _in_process(tmp_path / "cmp", "+protocol=controller_comparison", "protocol.n=3", f"protocol.residual=[{ckpt}]")
    entries = json.loads((tmp_path / "cmp" / "protocol_summary.json").read_text())
    assert [e["controller"] for e in entries] == ["nominal", "residual"]
    for e in entries:
        derived, rows = first_rows_summary(e, 2)
        policy = ["+experiment=nominal"] if e["checkpoint"] is None else ["+experiment=residual", f"checkpoint={ckpt}"]
        cfg = make_cfg(*policy, "eval.bank=controller_3mm", "eval.n=2", *FAST)
        direct = evaluate(cfg, tmp_path / e["controller"])
        assert derived["protocol"] == "evaluate" and derived["n"] == 2
        for key in ("controller", "robot", "bank", "success_rate", "success_rate_paper", "failures", "stuck_releases"):
            assert derived[key] == direct[key], key
        assert set(SETTING_KEYS) == set(setting(cfg))
        for key in SETTING_KEYS:  # the report keeps rows of another setting apart: the derived one keeps its own
            assert derived[key] == direct[key], key
        if e["checkpoint"] is not None:
            assert (derived["seed"], derived["train_frames"]) == (direct["seed"], direct["train_frames"])
        with open(tmp_path / e["controller"] / "results.csv") as fh:
            want = list(csv.DictReader(fh))
        assert [(r["id"], r["success"], r["failure_mode"], r["steps"]) for r in rows] == [
            (int(w["id"]), w["success"] == "True", w["failure_mode"], int(w["steps"])) for w in want
        ]
        assert [r["lateral_overlap_mm"] for r in rows] == pytest.approx([float(w["lateral_overlap_mm"]) for w in want], abs=1e-4)
    with pytest.raises(Exception, match="has 3 of the first 4 rows"):
        first_rows_summary(entries[0], 4)


def test_first_rows_script_without_a_protocol_dir_is_one_line_error(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(REPO_ROOT / "tools" / "first_rows.py"), str(tmp_path), "200", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO_ROOT,
        env=SCRIPT_ENV,
    )
    assert proc.returncode == 2 and "protocol_summary.json not found" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow
def test_deployment_results_script_runs_banks_transfer_paired_video_and_report(ckpt, tmp_path):
    proc = run_cmd(
        [
            "bookrl.train",
            "+experiment=deployment_margin",  # the conditions the script runs in below (EXPERIMENT)
            "train=tiny",
            "env.num_workers=0",
            "train.total_frames=128",
            "train.eval_n=1",
            "env.episode_s=1.0",
            f"hydra.run.dir={tmp_path / 'train'}",
        ]
    )
    deploy = proc.stdout.strip().splitlines()[-1]
    out = tmp_path / "out"
    # under the margin conditions: every command runs under EXPERIMENT (the default, deployment, is the same line)
    env = {**SCRIPT_ENV, "EVAL_N": "1", "NUM_ENVS": "1", "EXPERIMENT": "deployment_margin"}
    res = subprocess.run(
        ["bash", str(REPO_ROOT / "tools" / "deployment_results.sh"), deploy, ckpt, str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    summaries = {d.name: json.loads((d / "summary.json").read_text()) for d in out.iterdir() if (d / "summary.json").is_file()}
    assert set(summaries) == {
        "nominal_deploy_xarm7_3mm",
        "deployment_deploy_xarm7_3mm",
        "nominal_deploy_xarm7_3p84mm",
        "deployment_deploy_xarm7_3p84mm",
        "panda_deploy_xarm7_3mm",
        "nominal_deploy_xarm7_3mm_static",
        "deployment_deploy_xarm7_3mm_static",
    }
    for name, s in summaries.items():
        neighbours = "static" if name.endswith("_static") else "dynamic"
        assert (s["robot"], s["control_hz"], s["neighbours"], s["n"]) == ("xarm7", 20, neighbours, 1), name
        assert (s["settle_s"], s["hover_mm"], s["stuck_release"]) == (0.25, 5.0, True), name
        assert s["bank"] == ("deploy_xarm7_3p84mm" if "3p84" in name else "deploy_xarm7_3mm")
    assert summaries["panda_deploy_xarm7_3mm"]["checkpoint"] == ckpt
    paired = json.loads((out / "paired" / "paired.json").read_text())
    assert (paired["slot_error"], paired["book_pose"], paired["table"]["n"]) == ("drawn", "from_tcp", 3)
    assert (out / "report.md").is_file() and res.stdout.strip().splitlines()[-1].startswith("deployment_results: ")
    # a video only where the nominal fails a condition that the policy seats; otherwise a note says so
    assert list((out / "video").glob("*.mp4")) or "no video" in res.stderr
    bad = subprocess.run(
        ["bash", str(REPO_ROOT / "tools" / "deployment_results.sh"), deploy, ckpt, str(tmp_path / "bad")],
        capture_output=True,
        text=True,
        timeout=60,
        env={**env, "EXPERIMENT": "deploy"},
    )
    assert bad.returncode == 2 and bad.stderr.startswith("error: EXPERIMENT=deploy is not an experiment"), bad.stderr


@pytest.mark.slow
def test_run_protocols_script_runs_every_protocol_extras_and_headline_runs_as_jobs_into_one_layout(ckpt, tmp_path):
    import shutil

    spaced = tmp_path / "a dir with spaces" / "policy.pt"  # every path reaches its command as one argument
    spaced.parent.mkdir()
    ckpt = str(shutil.copyfile(ckpt, spaced))
    out = tmp_path / "out"
    env = {**SCRIPT_ENV, "EVAL_N": "1", "NUM_ENVS": "1", "HEADLINE": ckpt, "LANES": "2", "EXTRA_ARGS": "env.episode_s=1.0"}
    res = subprocess.run(
        ["bash", str(REPO_ROOT / "tools" / "run_protocols.sh"), ckpt, "", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
        env=env,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    from bookrl.analysis.labels import PROTOCOLS

    for name in PROTOCOLS:
        assert (out / name / ("paired.json" if name == "paired" else "protocol_summary.json")).is_file(), name
    tag = f"residual_{Path(ckpt).stem}"
    for extra in ("dynamic", "books", "xarm7", "static200"):
        for who in ("nominal", tag):
            s = json.loads((out / f"{extra}_{who}" / "summary.json").read_text())
            assert s["n"] == 1 and s["controller"] == who.split("_")[0], (extra, who)
    headline = json.loads((out / "30M" / "controller_comparison" / "protocol_summary.json").read_text())
    assert [r["controller"] for r in headline] == ["residual"]  # no nominal again
    # the layout the report reads: a run dir and a log per command, the first rows, and the job list
    runs = [*PROTOCOLS, *(f"{x}_{w}" for x in ("dynamic", "books", "xarm7") for w in ("nominal", tag)), "30M"]
    static = [f"static200_{w}" for w in ("nominal", tag)]
    assert {p.name for p in out.iterdir()} == {*runs, *(f"{r}.log" for r in runs if r != "30M"), *static, "jobs"}
    assert {p.name for p in (out / "30M").iterdir()} == {
        "controller_comparison",
        "deployment_matched",
        "controller_comparison.log",
        "deployment_matched.log",
    }
    assert {p.name for p in (out / "jobs").iterdir()} == {"jobs.yaml", "multirun.yaml"}
    ended = {line.split(": ")[0] for line in res.stdout.splitlines() if re.match(r"\S+: \d+ s  \{", line)}
    assert ended == {*runs[:-1], "30M/controller_comparison", "30M/deployment_matched"}  # each job's line: NAME: WALL s  {...}


# ------------------------------------------------------------------ paired protocol


def test_paired_conditions_cross_levels_locations_and_signed_perturbations_on_one_shelf():
    from bookrl.protocols.paired import paired_conditions
    from bookrl.scenario import PERTURBATIONS

    cfg = make_cfg("+protocol=paired", "robot=panda")
    p = cfg.protocol
    assert len(p.clearances_mm) == len(p.locations) == 3
    rows = paired_conditions(cfg.env, p, 7)
    assert len(rows["index"]) == 30
    thick = rows["book_size"][:, 1]
    for level, clearance in enumerate(p.clearances_mm):
        m = rows["level"] == level
        assert m.sum() == 10
        assert np.allclose(rows["clearance_m"][m], clearance / 1000)
        slots = rows["slot_index"][m]
        assert set(slots.tolist()) == set(p.locations)  # every constraint-location pair appears
        gaps = rows["gaps"][np.flatnonzero(m), slots]
        assert np.allclose(gaps, thick[m] + clearance / 1000)
        signs = sorted(
            zip(
                np.sign(np.round(rows["p_lateral"][m], 9)).astype(int).tolist(),
                np.sign(np.round(rows["p_yaw"][m], 9)).astype(int).tolist(),
            )
        )
        assert signs == sorted([(0, 0), (0, 0), (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)])
    nz_lat = rows["p_lateral"][rows["p_lateral"] != 0]
    nz_yaw = rows["p_yaw"][rows["p_yaw"] != 0]
    assert np.allclose(np.abs(nz_lat), p.lateral_mm / 1000) and np.allclose(np.abs(nz_yaw), np.radians(p.yaw_deg))
    for name in PERTURBATIONS:
        if name not in ("p_lateral", "p_yaw"):
            assert np.all(rows[name] == 0.0), name
    assert np.all(rows["joint_noise"] == 0.0)
    # Exactly one open gap: every other gap is an ordinary between-book gap.
    lo, hi = cfg.env.shelf.other_gap_m
    others = np.ones_like(rows["gaps"], bool)
    others[np.arange(30), rows["slot_index"]] = False
    assert np.all((rows["gaps"][others] >= lo) & (rows["gaps"][others] <= hi))
    # One shelf: the neighbour layout is the same in every condition.
    assert np.all(rows["neigh_thickness"] == rows["neigh_thickness"][0])


# Content hashes (bookrl.banks.content_hash) of the paired conditions of conf/protocol/paired.yaml: the rows
# before protocol.slot_error existed (one shelf; a layout per condition), and the slot_error=drawn rows.
PAIRED_SHA256 = "ab308b3c7ce6e0d2464de0fe96e457b2f84f5bd42be03a4b9ab8480deaeed326"
PAIRED_PER_LAYOUT_SHA256 = "a17518de69f326afd3e3d4b41835ebc0bdc210f00f2d32e091940d3c0ac6ef0d"
PAIRED_DRAWN_SHA256 = "9ad1b185a3aad73e500d0f421f6f48c50f73cee574c11c78290d5bc6a5209d8f"


def _paired_rows(*overrides):
    from bookrl.protocols.paired import paired_conditions

    cfg = make_cfg("+protocol=paired", "robot=panda", *overrides)
    return cfg, paired_conditions(cfg.env, cfg.protocol, 7)


@pytest.mark.slow
def test_paired_conditions_are_those_of_before_the_slot_error_option_and_every_bank_keeps_its_hash():
    from bookrl import banks

    assert make_cfg("+protocol=paired").protocol.slot_error == "none"  # the default: the paper's conditions
    assert banks.content_hash(_paired_rows()[1]) == PAIRED_SHA256
    assert banks.content_hash(_paired_rows("protocol.slot_error=none")[1]) == PAIRED_SHA256
    assert banks.content_hash(_paired_rows("protocol.shared_layout=false")[1]) == PAIRED_PER_LAYOUT_SHA256
    # scenario.perturbation_draw is the one draw of every bank: each regenerates to its manifest hash.
    cfg, manifest = make_cfg(), banks.read_manifest()
    assert set(manifest) == set(banks.RECIPES)
    for name in banks.RECIPES:
        assert banks.content_hash(banks.generate(name, cfg.env, 7)) == manifest[name]["sha256"], name


@pytest.mark.slow
def test_paired_slot_error_drawn_adds_the_banks_slot_error_to_the_paper_conditions():
    from scipy.stats import ks_2samp, kstest

    from bookrl import banks
    from bookrl.scenario import SLOT_ERROR_FIELDS

    cfg, none = _paired_rows()
    _, drawn = _paired_rows("protocol.slot_error=drawn")
    # The paper's conditions unchanged (levels, locations, shelf, +-3 mm / +-3 deg offsets, zero other errors) ...
    assert set(drawn) == set(none)
    for key in set(none) - set(SLOT_ERROR_FIELDS):
        np.testing.assert_array_equal(drawn[key], none[key], err_msg=key)
    assert np.all(none["e_lateral"] == 0) and np.all(none["e_yaw"] == 0)
    # ... plus a slot error per condition, inside the training range (scale 1), every one its own.
    bound = {"e_lateral": cfg.env.perturbation.slot_lateral_m, "e_yaw": np.radians(cfg.env.perturbation.slot_yaw_deg)}
    for name in SLOT_ERROR_FIELDS:
        assert np.all(np.abs(drawn[name]) <= bound[name]) and len(np.unique(drawn[name])) == 30, name
    # Frozen: the same seed gives the same rows (the pinned hash), another seed other errors; a condition's
    # error does not depend on whether the conditions share one shelf.
    assert banks.content_hash(drawn) == banks.content_hash(_paired_rows("protocol.slot_error=drawn")[1]) == PAIRED_DRAWN_SHA256
    _, other = _paired_rows("protocol.slot_error=drawn", "protocol.seed=3106")
    assert not np.any(other["e_lateral"] == drawn["e_lateral"])
    _, per_layout = _paired_rows("protocol.slot_error=drawn", "protocol.shared_layout=false")
    np.testing.assert_array_equal(per_layout["e_yaw"], drawn["e_yaw"])
    # The spread is the other banks' draw: over 100 seeds (3,000 conditions), the same distribution as the
    # controller_3mm bank's errors (two-sample KS) and uniform over +-the range.
    from bookrl.protocols.paired import paired_conditions

    bank = banks.generate("controller_3mm", cfg.env, 7)
    p = make_cfg("+protocol=paired", "protocol.slot_error=drawn").protocol
    many = []
    for seed in range(100):
        p.seed = seed
        many.append(paired_conditions(cfg.env, p, 7))
    for name in SLOT_ERROR_FIELDS:
        ours = np.concatenate([r[name] for r in many])
        assert ks_2samp(ours, bank[name]).pvalue > 0.01, name
        assert kstest(ours / bound[name], "uniform", args=(-1.0, 2.0)).pvalue > 0.01, name
        assert np.abs(ours).max() > 0.99 * bound[name] and abs(np.std(ours) / np.std(bank[name]) - 1) < 0.1, name


def test_paired_protocol_with_drawn_slot_errors_records_them_per_condition(tmp_path):
    import csv

    # Nominal against itself (no checkpoint needed): the same controller on the same conditions agrees.
    _in_process(
        tmp_path, "+protocol=paired", "robot=panda", "protocol.n=1", "protocol.slot_error=drawn", "protocol.controller_b=nominal"
    )
    paired = json.loads((tmp_path / "paired.json").read_text())
    assert paired["slot_error"] == "drawn" and paired["book_pose"] == "true"
    assert paired["table"]["n"] == 3 and paired["table"]["a_only"] == paired["table"]["b_only"] == 0
    _, rows = _paired_rows("protocol.slot_error=drawn")
    first = rows["perturbation"] < 1
    lines = list(csv.DictReader(open(tmp_path / "paired_conditions.csv")))
    np.testing.assert_allclose([float(x["slot_lateral_mm"]) for x in lines], rows["e_lateral"][first] * 1000, atol=1e-3)
    np.testing.assert_allclose([float(x["slot_yaw_deg"]) for x in lines], np.degrees(rows["e_yaw"][first]), atol=1e-3)
    assert "perceived-slot error drawn" in (tmp_path / "paired_table.md").read_text()


def test_paired_protocol_writes_the_paired_table_that_the_report_reads(ckpt, tmp_path):
    # The default robot is the xArm7; the Panda keeps this test independent of the second embodiment.
    # trained at 60 Hz, run at the paired protocol's 20 Hz: a deliberate transfer, recorded in every summary
    out = _in_process(
        tmp_path, "+protocol=paired", "robot=panda", "protocol.n=1", f"protocol.residual=[{ckpt}]", "transfer=[env.control_hz]"
    )
    assert out["n"] == 3
    paired = json.loads((tmp_path / "paired.json").read_text())
    assert paired["controller_a"] == "nominal" and paired["controller_b"] == "residual"
    assert paired["control_hz"] == 20 and paired["neighbours"] == "dynamic"
    assert paired["slot_error"] == "none" and paired["book_pose"] == "true"  # the paper's conditions, the true pose
    residual = [s for s in paired["summaries"] if s["controller"] == "residual"]
    assert residual and all(s["transfer"] == {"env.control_hz": {"trained": 60, "used": 20}} for s in residual)
    t = paired["table"]
    assert t["n"] == 3 and t["both_succeed"] + t["both_fail"] + t["a_only"] + t["b_only"] == 3
    assert set(paired["marginal"]) == {"loose", "medium", "tight"}
    # the paper's verdict beside the task's: its own 2x2 table, and in every level summary and condition line
    tp = paired["table_paper"]
    assert tp["n"] == 3 and tp["both_succeed"] + tp["both_fail"] + tp["a_only"] + tp["b_only"] == 3
    with open(tmp_path / "paired_conditions.csv") as fh:
        lines = list(csv.DictReader(fh))
    assert len(lines) == 3
    for summ in paired["summaries"]:
        col = [int(r[f"{summ['controller']}_success_paper"]) for r in lines if r["level"] == summ["level"]]
        assert summ["success_rate_paper"] == sum(col) / len(col)
    assert (tmp_path / "paired_table.csv").is_file() and (tmp_path / "paired_table.md").is_file()
    from bookrl.reporting.document import run as report_run

    assert "Paired protocol" in report_run([str(tmp_path)]).read_text()


# ------------------------------------------------------------------ rollout


@pytest.mark.slow
def test_rollout_writes_a_side_by_side_video_and_keyframes_from_a_checkpoint(ckpt, tmp_path):
    import imageio.v3 as iio

    proc = run_cmd(
        [
            "bookrl.rollout",
            "+experiment=residual",
            f"checkpoint={ckpt}",
            "rollout.ids=[1]",
            "rollout.side_by_side=true",
            "rollout.keyframes=true",
            "rollout.every=10",
            "rollout.width=160",
            "rollout.height=120",
            "rollout.hold_s=0.5",
            "env.episode_s=1.0",
            f"hydra.run.dir={tmp_path}",
        ]
    )
    out = last_json(proc)
    assert len(out["videos"]) == 1 and len(out["keyframes"]) == 1
    video = Path(out["videos"][0])
    assert video.suffix == ".mp4" and video.stat().st_size > 0
    frames = iio.imread(video)
    assert frames.ndim == 4 and frames.shape[1:] == (120, 320, 3)  # nominal | residual, side by side
    assert frames.shape[0] >= 2 and frames.std() > 0
    assert Path(out["keyframes"][0]).is_file()
    assert set(out["results"]) == {"nominal", "residual"}


def test_rollout_writes_a_gif_of_the_nominal_controller(tmp_path):
    import imageio.v3 as iio

    from bookrl.video.rollout import rollout

    cfg = make_cfg(
        "+experiment=nominal",
        "+rollout=default",
        "rollout.format=gif",
        "rollout.every=15",
        "rollout.width=96",
        "rollout.height=64",
        "rollout.hold_s=0",
        "env.episode_s=1.0",
    )
    out = rollout(cfg, tmp_path)
    frames = iio.imread(out["videos"][0])
    assert frames.shape[1:3] == (64, 96) and frames.shape[0] >= 2
