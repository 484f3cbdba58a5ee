#!/usr/bin/env bash
# Every protocol at full size, as docs/results were made. Usage:
#   scripts/run_protocols.sh RESIDUAL_CKPT [PPO_ONLY_CKPT] [OUT_DIR]
# Each command's last stdout line is its JSON summary (wall_s included); logs go to OUT_DIR/*.log, and
# each protocol's outputs to OUT_DIR/<protocol name>.
set -euo pipefail
set -f   # no globbing: overrides contain [ ]
cd "$(dirname "$0")/.."
R=${1:?residual checkpoint}
P=${2:-}
OUT=${3:-outputs/protocols_full}
N=${NUM_ENVS:-64}
mkdir -p "$OUT"
run() {   # name, then the command's arguments
    local name=$1; shift
    local t0=$SECONDS
    python -m "$@" env.num_envs="$N" hydra.run.dir="$OUT/$name" eval.progress=false > "$OUT/$name.log" 2>&1
    echo "$name: $((SECONDS - t0)) s  $(tail -n 1 "$OUT/$name.log" | cut -c1-160)"
}
PPO=${P:+protocol.ppo_only=[$P]}   # used by the protocols whose runs include ppo_only (controller_comparison)
# The paper's protocols (bookrl/analysis/labels.py), one run dir OUT_DIR/NAME each.
PROTOCOLS=$(python -c 'from bookrl.analysis.labels import PROTOCOLS; print(*PROTOCOLS)')
for name in $PROTOCOLS; do
    run "$name"       bookrl.protocol +protocol="$name" protocol.residual="[$R]" $PPO
done
# Beyond the paper: book variation, movable neighbours, the xArm7 (first 500 / 200 conditions).
for c in nominal residual; do
    ck=$([ "$c" = residual ] && echo "checkpoint=$R" || true)
    run "books_$c"        bookrl.evaluate +experiment=$c $ck eval.bank=books_3mm
    run "dynamic_$c"      bookrl.evaluate +experiment=$c $ck eval.bank=controller_3mm eval.n=200 env.neighbours=dynamic
    run "static200_$c"    bookrl.evaluate +experiment=$c $ck eval.bank=controller_3mm eval.n=200
    run "xarm7_$c"        bookrl.evaluate +experiment=$c $ck eval.bank=controller_3mm eval.n=200 robot=xarm7
done
