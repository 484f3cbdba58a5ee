#!/usr/bin/env bash
# The README's results from the policies shipped in policies/: every protocol at full size for the three
# residual seeds and ppo_only at one budget (tools/run_protocols.sh), the paper's two headline protocols for
# the 30M-transition policy, the training-dynamics figure over the seeds' logs (runs/NAME/logs) and
# `python -m bookrl.report` of it all beside the paper's numbers. Usage:
#   tools/reproduce.sh [OUT_DIR]                     (default outputs/reproduce)
# RESIDUAL / PPO_ONLY / RESIDUAL_30M (comma-separated names in policies/manifest.json; empty = skip) replace
# the default set, e.g.  RESIDUAL=residual_ppo10M_s0 PPO_ONLY= RESIDUAL_30M= tools/reproduce.sh outputs/s0
# PHYSICS: the overrides of the physics and verdict the policies are evaluated on (default: the soft model under the
# paper's verdict, on which the default set was trained and the README's soft-model tables were measured; PHYSICS=
# for the default physics and the task's verdict).
# The commands run as tools/run_protocols.sh runs them (LANES, WORKERS, NUM_ENVS, EVAL_N, EXTRA_ARGS; LAUNCHER: a
# cluster's Hydra launcher instead of the local lanes, docs/evaluation.md).
# The last line is the wall time; the committed tables were made with it (README, "Measured results").
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-outputs/reproduce}
RESIDUAL=${RESIDUAL-residual_ppo10M_s0,residual_ppo10M_s1,residual_ppo10M_s2}
PPO_ONLY=${PPO_ONLY-ppo_only_ppo10M_s0}
RESIDUAL_30M=${RESIDUAL_30M-residual_ppo30M_s0}
PHYSICS=${PHYSICS-env=soft env.success.max_overlap_mm=null}
export EXTRA_ARGS="$PHYSICS ${EXTRA_ARGS:-}"
ckpts() {   # names -> policies/NAME.pt, comma-separated; a name missing from policies/ is an error
    local out=() name names
    [ -n "$1" ] || return 0
    IFS=, read -ra names <<< "$1"
    for name in "${names[@]}"; do
        [ -f "policies/$name.pt" ] || { echo "error: policies/$name.pt not found (shipped: $(cd policies && ls *.pt | tr '\n' ' '))" >&2; exit 2; }
        out+=("policies/$name.pt")
    done
    (IFS=,; echo "${out[*]}")
}
R=$(ckpts "$RESIDUAL")
P=$(ckpts "$PPO_ONLY")
R30=$(ckpts "$RESIDUAL_30M")
[ -n "$R" ] || { echo "error: RESIDUAL names no policy" >&2; exit 2; }
t0=$SECONDS
HEADLINE="$R30" tools/run_protocols.sh "$R" "$P" "$OUT"   # the 30M policy: the two headline protocols
logs=()
IFS=, read -ra names <<< "$RESIDUAL"
for name in "${names[@]}"; do [ -d "runs/$name/logs" ] && logs+=("runs/$name"); done
if [ ${#logs[@]} -gt 0 ]; then
    python -m bookrl.analysis.figures "${logs[@]}" --out "$OUT/training_dynamics"
else
    echo "note: no training logs under runs/ for $RESIDUAL: no training-dynamics figure" >&2
fi
python -m bookrl.report "$OUT" --out "$OUT/report.md"
echo "reproduce: $((SECONDS - t0)) s"
