#!/usr/bin/env bash
# The deployment results of a policy (trained with +experiment=deployment): the frozen deployment banks
# for it and for the nominal (task and paper verdicts, failure modes, neighbour disturbance: the summaries; and
# deploy_xarm7_3mm with fixed neighbours), the
# Panda 60 Hz fixed-neighbour policy transferred (what transfer costs), the paired protocol with a shelf and a
# book per condition and drawn slot errors (experiments/deployment/results/paired_regime.md), a side-by-side video of the
# first condition of deploy_xarm7_3mm that the nominal fails and the policy seats, and the report. Usage:
#   tools/deployment_results.sh DEPLOY_CKPT [PANDA_CKPT] [OUT_DIR]
# PANDA_CKPT defaults to policies/residual_ppo30M_s0.pt ('' = skip); OUT_DIR to outputs/deployment;
# NUM_ENVS (default 64) sets env.num_envs; the commands are a job list run by `python -m bookrl.jobs` as in
# tools/run_protocols.sh (LANES, WORKERS, LAUNCHER, EXTRA_ARGS the same; the video after them, here);
# EVAL_N (a smoke run) the conditions per bank and per paired level; EXPERIMENT (default deployment, the conditions
# the policy was trained in) the experiment every command runs under, e.g. EXPERIMENT=deployment_margin
# (experiments/deployment/results/settle.md, release_floor.md). The last line is the wall time.
set -euo pipefail
set -f   # no globbing: overrides contain [ ]
cd "$(dirname "$0")/.."
D=${1:?deployment checkpoint}
P=${2-policies/residual_ppo30M_s0.pt}
OUT=${3:-outputs/deployment}
N=${NUM_ENVS:-64}
EXP=${EXPERIMENT:-deployment}
[ -f "conf/experiment/$EXP.yaml" ] || { echo "error: EXPERIMENT=$EXP is not an experiment (conf/experiment: $(ls conf/experiment | sed -n 's/\.yaml$//p' | xargs))" >&2; exit 2; }
LANES=${LANES:-2}
WORKERS=${WORKERS:-$([ "$LANES" -gt 1 ] && echo 1 || echo 2)}
LAUNCHER=${LAUNCHER:-hydra/launcher=joblib hydra.launcher.n_jobs=$LANES}
common=(--num-envs "$N" --workers "$WORKERS" --extra "${EXTRA_ARGS:-}")
t0=$SECONDS
plan=$(python tools/plan_jobs.py deployment "$OUT" "$D" "$P" --experiment "$EXP" ${EVAL_N:+--eval-n "$EVAL_N"} "${common[@]}")
python -m bookrl.jobs -m plan="$plan" $LAUNCHER   # the video below picks its condition from two of these
id=$(python - "$OUT/nominal_deploy_xarm7_3mm/results.csv" "$OUT/deployment_deploy_xarm7_3mm/results.csv" <<'PY'
import csv, sys
nominal, policy = ({r["id"]: r["success"] == "True" for r in csv.DictReader(open(p))} for p in sys.argv[1:3])
print(next((i for i in sorted(nominal, key=int) if not nominal[i] and policy[i]), ""))
PY
)
if [ -n "$id" ]; then
    video=$(python tools/plan_jobs.py job "$OUT" --list video "${common[@]}" video bookrl.rollout +experiment="$EXP" \
        checkpoint="$D" eval.bank=deploy_xarm7_3mm "rollout.ids=[$id]" rollout.side_by_side=true)
    python -m bookrl.jobs plan="$video" job=video
else
    echo "note: no condition of deploy_xarm7_3mm that the nominal fails and the policy seats: no video" >&2
fi
python -m bookrl.report "$OUT" --out "$OUT/report.md"
echo "deployment_results: $((SECONDS - t0)) s"
