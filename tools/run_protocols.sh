#!/usr/bin/env bash
# Every protocol at full size, as docs/results were made. Usage:
#   tools/run_protocols.sh RESIDUAL_CKPTS [PPO_ONLY_CKPTS] [OUT_DIR]
# RESIDUAL_CKPTS / PPO_ONLY_CKPTS: one checkpoint, or several separated by commas (one per training
# seed: the paper's protocols then report mean +- sample SD over them).
# Each command's last stdout line is its JSON summary (wall_s included); logs go to OUT_DIR/*.log, and
# each protocol's outputs to OUT_DIR/<protocol name>. NUM_ENVS (default 64) sets env.num_envs. The commands run
# LANES (default 2) at a time, longest first (tools/lib.sh). HEADLINE: checkpoint(s), comma-separated, run
# on the paper's two headline protocols only (comparison, deployment-matched), without nominal again, in
# OUT_DIR/30M/ (tools/reproduce.sh: the policy at the paper's full budget). EVAL_N (a smoke run): the first
# EVAL_N conditions of every bank (of every paired level) instead of the full sizes.
set -euo pipefail
set -f   # no globbing: overrides contain [ ]
cd "$(dirname "$0")/.."
R=${1:?residual checkpoint(s), comma-separated}
P=${2:-}
OUT=${3:-outputs/protocols_full}
N=${NUM_ENVS:-64}
PN=(${EVAL_N:+protocol.n=$EVAL_N})   # protocols: whole banks unless a smoke run
BN=(${EVAL_N:+eval.n=$EVAL_N})       # books_3mm: the whole bank (500)
N200=${EVAL_N:-200}                # movable neighbours, the xArm7: the first 200 conditions
# Every list is an array, so that a checkpoint path may hold spaces (tests/test_protocol.py runs one so).
IFS=, read -ra RS <<< "$R"
IFS=, read -ra PS <<< "$P"
for ck in "${RS[@]}" "${PS[@]}"; do
    [ -f "$ck" ] || { echo "error: checkpoint not found: $ck" >&2; exit 2; }
done
mkdir -p "$OUT"
source tools/lib.sh   # run / lane NAME MODULE ARGS...
PPO=(${P:+"protocol.ppo_only=[$P]"})   # used by the protocols whose runs include ppo_only (controller_comparison)
# The paper's protocols (bookrl/analysis/labels.py), one run dir OUT_DIR/NAME each.
PROTOCOLS=$(python -c 'from bookrl.analysis.labels import PROTOCOLS; print(*PROTOCOLS)')
for name in $PROTOCOLS; do
    lane "$name"      bookrl.protocol +protocol="$name" protocol.residual="[$R]" "${PPO[@]}" "${PN[@]}"
done
# Beyond the paper: book variation, movable neighbours, the xArm7 (first 500 / 200 conditions); the
# nominal once, each residual seed in its own run dir (the report aggregates them over seeds). Their
# reference, the Panda with fixed neighbours on the same 200 conditions, is the first 200 rows of the
# comparison above (static200_TAG, once every lane has ended), not a second run of them.
tags=(nominal) && cks=("")
for ck in "${RS[@]}"; do tags+=("residual_$(basename "$ck" .pt)") && cks+=("$ck"); done
controller() {   # controller K: the controller overrides of tags[K], into the array CTL
    if [ -n "${cks[$1]}" ]; then CTL=(+experiment=residual "checkpoint=${cks[$1]}"); else CTL=(+experiment=nominal); fi
}
for k in "${!tags[@]}"; do   # movable neighbours first: the longest of these
    controller "$k"
    lane "dynamic_${tags[k]}"  bookrl.evaluate "${CTL[@]}" eval.bank=controller_3mm eval.n="$N200" env.neighbours=dynamic
done
if [ -n "${HEADLINE:-}" ]; then
    for name in controller_comparison deployment_matched; do
        lane "30M/$name" bookrl.protocol +protocol="$name" "protocol.runs=[{controller:residual,checkpoints:[$HEADLINE]}]" "${PN[@]}"
    done
fi
for k in "${!tags[@]}"; do
    controller "$k"
    lane "books_${tags[k]}"    bookrl.evaluate "${CTL[@]}" eval.bank=books_3mm "${BN[@]}"
    lane "xarm7_${tags[k]}"    bookrl.evaluate "${CTL[@]}" eval.bank=controller_3mm eval.n="$N200" robot=xarm7 "transfer=[robot.name]"
done
lanes_wait
python tools/first_rows.py "$OUT/controller_comparison" "$N200" "$OUT" --prefix static200 --controllers nominal,residual
