"""The env's throughput against the raw physics bound of the same scenes: the batched env stepped (zero residual
on the nominal, partial resets as a collector does them), then stepSimulation alone in the same workers; their
transitions/s, ratio and where the env's time went, with a reference configuration measured alternately."""

from __future__ import annotations

import sys
import time

import torch

from bookrl.errors import positive_int
from bookrl.factory import make_env


def bench(cfg) -> dict:
    """The configured model and (bench.reference non-empty) a reference configuration, measured
    alternately bench.repeats times each in this run; each figure is the best of its repeats (the
    least disturbed by other load), so both raw bounds and their ratio come from one run."""
    runs, ref_runs, overrides, repeats = alternately(cfg, measure)
    best = lambda rs, key: max(r[key] for r in rs)  # noqa: E731
    out = max(runs, key=lambda r: r["env_tps"])
    out["raw_bound_tps"] = best(runs, "raw_bound_tps")
    out["ratio"] = round(out["env_tps"] / out["raw_bound_tps"], 3)
    out["repeats"] = repeats
    if int(cfg.bench.dynamic_steps) > 0:  # the same env with movable neighbour books
        dyn_cfg = with_overrides(cfg, ["env.neighbours=dynamic", f"bench.steps={int(cfg.bench.dynamic_steps)}"])
        print("movable neighbours (env.neighbours=dynamic):", file=sys.stderr)
        out["dynamic_tps"] = measure(dyn_cfg)["env_tps"]
    if ref_runs:
        ref = {"env_tps": best(ref_runs, "env_tps"), "raw_bound_tps": best(ref_runs, "raw_bound_tps")}
        out["reference"] = {"overrides": overrides, **ref}
        out["raw_bound_ratio_vs_reference"] = round(out["raw_bound_tps"] / ref["raw_bound_tps"], 3)
        out["env_ratio_vs_reference"] = round(out["env_tps"] / ref["env_tps"], 3)
    return out


def alternately(cfg, measure_fn):
    """measure_fn(cfg) and, with bench.reference, measure_fn of the reference configuration, alternately
    bench.repeats times each: (runs, reference runs, the reference's overrides, repeats)."""
    overrides = list(cfg.bench.reference or [])
    repeats = positive_int(cfg.bench.repeats, "bench.repeats")
    ref_cfg = with_overrides(cfg, overrides) if overrides else None
    runs, ref_runs = [], []
    for _ in range(repeats):
        runs.append(measure_fn(cfg))
        if ref_cfg is not None:
            print(f"reference configuration: {' '.join(overrides)}", file=sys.stderr)
            ref_runs.append(measure_fn(ref_cfg))
    return runs, ref_runs, overrides, repeats


def with_overrides(cfg, overrides):
    """A copy of cfg with dotted `key=value` overrides (values parsed as YAML, as on the command line)."""
    import yaml
    from omegaconf import OmegaConf

    from bookrl.errors import require

    out = cfg.copy()
    for item in overrides:
        require("=" in str(item), f"bench.reference entry '{item}' is not key=value")
        key, value = str(item).split("=", 1)
        require(
            OmegaConf.select(out, key, default="__missing__") != "__missing__",
            f"bench.reference key '{key}' does not exist in the configuration",
        )
        OmegaConf.update(out, key, yaml.safe_load(value), merge=False)
    return out


def measure(cfg) -> dict:
    from bookrl.episodes import EpisodeRunner

    n = positive_int(cfg.env.num_envs, "env.num_envs")
    t_build = time.perf_counter()
    env = make_env(cfg, mode="residual", contact_metrics=bool(cfg.bench.contact_metrics))
    build_s = time.perf_counter() - t_build
    task = env.task
    zeros = torch.zeros(n, 6)
    try:
        runner = EpisodeRunner(env, lambda td: td.set("action", zeros))
        runner.run(steps=int(cfg.bench.warmup_steps))
        task.timers.clear()
        task.pool.busy.clear()
        steps = int(cfg.bench.steps)
        t0 = time.perf_counter()
        resets = len(runner.run(steps=steps))
        env_s = time.perf_counter() - t0
        timers = dict(task.timers)
        busy = dict(task.pool.busy)
        t0 = time.perf_counter()
        for _ in range(steps):
            task.pool.raw_step(task.n_sub)
        raw_s = time.perf_counter() - t0
    finally:
        env.close()
    env_tps = n * steps / env_s
    raw_tps = n * steps / raw_s
    other = env_s - sum(timers.values())
    breakdown = {k: round(v / env_s, 3) for k, v in sorted(timers.items())}
    breakdown["control_obs_reward_torchrl"] = round(other / env_s, 3)
    print(
        f"scenes {n} over {task.pool.num_workers} workers, physics {cfg.env.physics_hz} Hz, control "
        f"{cfg.env.control_hz} Hz ({task.n_sub} substeps); build {build_s:.1f} s",
        file=sys.stderr,
    )
    print(f"env: {env_tps:8.0f} transitions/s ({steps} steps, {resets} episode resets)", file=sys.stderr)
    print(f"raw: {raw_tps:8.0f} transitions/s (stepSimulation alone, same scenes and workers)", file=sys.stderr)
    print("env time shares: " + ", ".join(f"{k} {v:.0%}" for k, v in breakdown.items()), file=sys.stderr)
    if busy.get("step_max"):
        phys = timers.get("physics_and_ipc", 0.0)
        print(
            f"inside physics_and_ipc: slowest worker busy {busy['step_max'] / env_s:.0%} of env time "
            f"(mean worker {busy['step_mean'] / env_s:.0%}); pipe round trips + waiting "
            f"{(phys - busy['step_max']) / env_s:.0%}",
            file=sys.stderr,
        )
        breakdown["worker_busy_max"] = round(busy["step_max"] / env_s, 3)
        breakdown["worker_busy_mean"] = round(busy["step_mean"] / env_s, 3)
    return {
        "env_tps": round(env_tps, 1),
        "raw_bound_tps": round(raw_tps, 1),
        "ratio": round(env_tps / raw_tps, 3),
        "num_envs": n,
        "num_workers": int(task.pool.num_workers),
        "physics_hz": int(cfg.env.physics_hz),
        "control_hz": int(cfg.env.control_hz),
        "time_shares": breakdown,
    }
