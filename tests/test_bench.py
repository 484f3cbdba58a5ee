"""The benchmarks measure and print; these tests check they run and report what they promise."""

import json
import subprocess
import sys

import pytest


def _bench(*args, timeout=300):
    cmd = [sys.executable, "-m", "bookrl.bench", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_env_bench_reports_both_raw_bounds_their_ratio_and_movable_neighbours(tmp_path):
    out = _bench(
        "env.num_envs=4",
        "env.num_workers=1",
        "bench.warmup_steps=2",
        "bench.steps=6",
        "bench.repeats=1",
        "bench.dynamic_steps=3",
        'bench.reference=["env.contact.static_maximal=false"]',
        f"hydra.run.dir={tmp_path}",
    )
    assert out["env_tps"] > 0 and out["raw_bound_tps"] > 0 and out["dynamic_tps"] > 0
    assert out["reference"]["overrides"] == ["env.contact.static_maximal=false"]
    ratio = out["raw_bound_tps"] / out["reference"]["raw_bound_tps"]
    assert abs(out["raw_bound_ratio_vs_reference"] - ratio) < 1e-3


@pytest.mark.slow
def test_train_bench_times_each_curriculum_stage(tmp_path):
    out = _bench(
        "bench.mode=train",
        "train=tiny",
        "bench.train_batches=2",
        "bench.repeats=1",
        "env.num_workers=1",
        f"hydra.run.dir={tmp_path}",
    )
    assert out["batches_timed"] == 4 and out["frames_per_batch"] == 8 * 16
    for key in ("train_tps", "collect_tps", "narrow_tps", "broad_tps"):
        assert out[key] > 0, key
    assert out["collect_tps"] >= out["train_tps"] and out["update_s_per_batch"] > 0


@pytest.mark.slow
def test_train_bench_measures_two_collectors_beside_one_in_the_same_run(tmp_path):
    out = _bench(
        "bench.mode=train",
        "train=tiny",
        "bench.train_batches=1",
        "bench.repeats=1",
        "env.num_workers=0",
        "train.collector.backend=multiprocess",
        "train.collector.num_collectors=2",
        'bench.reference=["train.collector.backend=local","train.collector.num_collectors=1"]',
        f"hydra.run.dir={tmp_path}",
    )
    assert (out["collector_backend"], out["num_collectors"]) == ("multiprocess", 2)
    ref = out["reference"]
    assert (ref["collector_backend"], ref["num_collectors"]) == ("local", 1) and ref["batches_timed"] == 2
    assert abs(out["train_ratio_vs_reference"] - out["train_tps"] / ref["train_tps"]) < 1e-3
