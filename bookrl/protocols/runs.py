"""The runs of a protocol: which (controller, checkpoint) pairs it evaluates, and one summary per run."""

from __future__ import annotations

import sys

from bookrl.analysis.stats import wilson_interval

NEEDS_NO_CHECKPOINT = ("nominal",)


def note(msg: str) -> None:
    print(f"note: {msg}", file=sys.stderr, flush=True)


def checkpoint_origin(
    path: str, controller: str, book_pose: str | None = None, forward_gate: bool | None = None, cfg=None
) -> dict:
    """{seed, train_frames} of a checkpoint (bookrl.checkpoint.origin); fails early on a wrong checkpoint
    (or, given book_pose / forward_gate, one the env cannot run: bookrl.checkpoint.check_compatible; given the
    protocol's cfg, one bound to another robot, rate or nominal: bookrl.binding)."""
    from bookrl import checkpoint as ckpt

    data = ckpt.load(path)
    ckpt.check_compatible(data, path, controller, book_pose=book_pose, forward_gate=forward_gate)
    moved = {}
    if cfg is not None:
        from bookrl.binding import check_binding

        moved = check_binding(data, path, cfg)
    return {**ckpt.origin(data), "policy_sha256": ckpt.identity(data), **({"transfer": moved} if moved else {})}


def plan_runs(runs_cfg, book_pose: str | None = None, forward_gate: bool | None = None, cfg=None) -> list[dict]:
    """[{controller, checkpoint, seed, train_frames, tag}] in config order; controllers without checkpoints are skipped.
    book_pose: the run's env.observation.book_pose, which every checkpoint must have been trained with;
    forward_gate: the run's env.control.forward_gate (a checkpoint trained with the gate needs it); cfg: the protocol's
    config, every checkpoint bound to its robot, rate and nominal (checked before the first run starts)."""
    plan = []
    for entry in runs_cfg:
        controller = str(entry["controller"])
        ckpts = entry.get("checkpoints", None)
        ckpts = [] if ckpts is None else ([str(ckpts)] if isinstance(ckpts, str) else [str(c) for c in ckpts])
        if controller in NEEDS_NO_CHECKPOINT:
            plan.append(
                {
                    "controller": controller,
                    "checkpoint": None,
                    "seed": None,
                    "train_frames": None,
                    "fine_tuned": False,
                    "tag": controller,
                }
            )
            continue
        if not ckpts:
            note(f"controller '{controller}' skipped: no checkpoints (protocol.{controller}=[a.pt,b.pt,...])")
            continue
        for k, path in enumerate(ckpts):
            plan.append(
                {
                    "controller": controller,
                    "checkpoint": path,
                    **checkpoint_origin(path, controller, book_pose, forward_gate, cfg),
                    "tag": f"{controller}_{k}",
                }
            )
    return plan


def run_summary(protocol, run, results, robot, bank, clearance_mm, scale, wall, path, x=None, env_setting=None) -> dict:
    from bookrl.evaluation import summarise

    s = summarise(results, run["controller"], robot, bank, clearance_mm, scale, wall, path, env_setting)
    k = sum(r["success"] for r in results)
    lo, hi = wilson_interval(k, s["n"])
    out = {
        "protocol": protocol,
        **s,
        "successes": int(k),
        "ci_low": lo,
        "ci_high": hi,
        "seed": run["seed"],
        "train_frames": run["train_frames"],
        "fine_tuned": run["fine_tuned"],
        "checkpoint": run["checkpoint"],
        "run": run["tag"],
    }
    for key in ("policy_sha256", "transfer"):  # the policy's content hash; a deliberate transfer=[...]
        if run.get(key):
            out[key] = run[key]
    if x is not None:
        out["point"] = float(x)
    return out
