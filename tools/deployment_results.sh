#!/usr/bin/env bash
# The deployment results of a policy (trained with +experiment=deployment): the frozen deployment banks
# for it and for the nominal (task and paper verdicts, failure modes, neighbour disturbance: the summaries; and
# deploy_xarm7_3mm with fixed neighbours), the
# Panda 60 Hz fixed-neighbour policy transferred (what transfer costs), the paired protocol with a shelf and a
# book per condition and drawn slot errors (experiments/deployment/results/paired_regime.md), a side-by-side video of the
# first condition of deploy_xarm7_3mm that the nominal fails and the policy seats, and the report. Usage:
#   tools/deployment_results.sh DEPLOY_CKPT [PANDA_CKPT] [OUT_DIR]
# PANDA_CKPT defaults to policies/residual_ppo30M_s0.pt ('' = skip); OUT_DIR to outputs/deployment;
# NUM_ENVS (default 64) sets env.num_envs, LANES (default 2) how many commands run at once (tools/lib.sh);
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
EN=${EVAL_N:+eval.n=$EVAL_N}
PN=${EVAL_N:+protocol.n=$EVAL_N}
for ck in "$D" ${P:+"$P"}; do
    [ -f "$ck" ] || { echo "error: checkpoint not found: $ck" >&2; exit 2; }
done
EXP=${EXPERIMENT:-deployment}
[ -f "conf/experiment/$EXP.yaml" ] || { echo "error: EXPERIMENT=$EXP is not an experiment (conf/experiment: $(ls conf/experiment | sed -n 's/\.yaml$//p' | xargs))" >&2; exit 2; }
X=+experiment=$EXP
mkdir -p "$OUT"
source tools/lib.sh   # run / lane NAME MODULE ARGS...
t0=$SECONDS
for bank in deploy_xarm7_3mm deploy_xarm7_3p84mm; do
    lane "nominal_$bank"    bookrl.evaluate $X controller=nominal eval.bank="$bank" $EN
    lane "deployment_$bank" bookrl.evaluate $X checkpoint="$D" eval.bank="$bank" $EN
done
for c in nominal deployment; do   # the same bank with fixed neighbours: what movable ones cost each controller
    if [ "$c" = nominal ]; then args=(controller=nominal); else args=(checkpoint="$D"); fi
    lane "${c}_deploy_xarm7_3mm_static" bookrl.evaluate $X "${args[@]}" eval.bank=deploy_xarm7_3mm \
        env.neighbours=static $EN
done
if [ -n "$P" ]; then   # trained with the simulator's book pose: evaluated with it
    lane panda_deploy_xarm7_3mm bookrl.evaluate $X env.observation.book_pose=true checkpoint="$P" \
        eval.bank=deploy_xarm7_3mm "transfer=[robot.name,env.control_hz]" $EN
fi
lane paired bookrl.protocol $X +protocol=paired protocol.slot_error=drawn protocol.shared_layout=false \
    "protocol.residual=[$D]" $PN
lanes_wait   # the video below picks its condition from two of these
id=$(python - "$OUT/nominal_deploy_xarm7_3mm/results.csv" "$OUT/deployment_deploy_xarm7_3mm/results.csv" <<'PY'
import csv, sys
nominal, policy = ({r["id"]: r["success"] == "True" for r in csv.DictReader(open(p))} for p in sys.argv[1:3])
print(next((i for i in sorted(nominal, key=int) if not nominal[i] and policy[i]), ""))
PY
)
if [ -n "$id" ]; then
    run video bookrl.rollout $X checkpoint="$D" eval.bank=deploy_xarm7_3mm "rollout.ids=[$id]" \
        rollout.side_by_side=true
else
    echo "note: no condition of deploy_xarm7_3mm that the nominal fails and the policy seats: no video" >&2
fi
python -m bookrl.report "$OUT" --out "$OUT/report.md"
echo "deployment_results: $((SECONDS - t0)) s"
