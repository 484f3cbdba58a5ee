#!/usr/bin/env bash
# Every protocol at full size, as docs/results were made. Usage:
#   tools/run_protocols.sh RESIDUAL_CKPTS [PPO_ONLY_CKPTS] [OUT_DIR]
# RESIDUAL_CKPTS / PPO_ONLY_CKPTS: one checkpoint, or several separated by commas (one per training
# seed: the paper's protocols then report mean +- sample SD over them).
# The commands are one job list (tools/plan_jobs.py, OUT_DIR/jobs/jobs.yaml), run by `python -m bookrl.jobs` through a
# Hydra launcher, longest first. Each command's log goes to OUT_DIR/NAME.log (its last line is its JSON summary, wall_s
# included), its outputs to OUT_DIR/NAME. The first failing command stops the others and the script, in one line.
# LANES (default 2): commands at once, through the joblib launcher; WORKERS (default 1 with lanes, else 2): the
# scene workers of each (on 2 cores two evaluations side by side take 0.74x the time of the two one after the other:
# docs/performance.md); LAUNCHER: the launcher overrides instead, e.g. a cluster's (docs/evaluation.md). NUM_ENVS
# (default 64) sets env.num_envs. HEADLINE: checkpoint(s), comma-separated, run on the paper's two headline protocols
# only (comparison, deployment-matched), without nominal again, in OUT_DIR/30M/ (tools/reproduce.sh: the policy at the
# paper's full budget). EVAL_N (a smoke run): the first EVAL_N conditions of every bank (of every paired level)
# instead of the full sizes. EXTRA_ARGS: overrides added to every command (smoke tests: EXTRA_ARGS=env.episode_s=1.0).
set -euo pipefail
set -f   # no globbing: overrides contain [ ]
cd "$(dirname "$0")/.."
R=${1:?residual checkpoint(s), comma-separated}
P=${2:-}
OUT=${3:-outputs/protocols_full}
LANES=${LANES:-2}
WORKERS=${WORKERS:-$([ "$LANES" -gt 1 ] && echo 1 || echo 2)}
LAUNCHER=${LAUNCHER:-hydra/launcher=joblib hydra.launcher.n_jobs=$LANES}
plan=$(python tools/plan_jobs.py protocols "$OUT" "$R" "$P" --headline "${HEADLINE:-}" ${EVAL_N:+--eval-n "$EVAL_N"} \
    --num-envs "${NUM_ENVS:-64}" --workers "$WORKERS" --extra "${EXTRA_ARGS:-}")   # checks the checkpoints first
python -m bookrl.jobs -m plan="$plan" $LAUNCHER
# The extras' reference, the Panda with fixed neighbours on their 200 conditions, is the first 200 rows of the
# comparison above (static200_TAG), not a second run of them.
python tools/first_rows.py "$OUT/controller_comparison" "${EVAL_N:-200}" "$OUT" --prefix static200 --controllers nominal,residual
