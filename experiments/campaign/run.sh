#!/usr/bin/env bash
# The paper's table at its budget: residual seeds 0, 1, 2 and ppo_only seed 0 at train=ppo (30M transitions each),
# on the default physics, verdict and training configuration. A run is longer than a working session, so each is
# trained in chunks (tools/park_run.py train): parked in runs/<experiment>_stiff30M_s<seed> (the name it is shipped
# under), resumed from there by the next invocation, skipped once parked at its budget. SIGTERM to the script stops
# the running chunk after its batch, parks it and stops the script (exit 3); commit runs/ and run the script again in
# the next session.
#   experiments/campaign/run.sh [JOBS (default "residual:0 residual:1 residual:2 ppo_only:0")]
# A smoke test: TRAIN="train=tiny env.num_workers=0" RUNS=... OUT=... experiments/campaign/run.sh residual:0
set -euo pipefail
cd "$(dirname "$0")/../.."
JOBS=${1:-residual:0 residual:1 residual:2 ppo_only:0}
OUT=${OUT:-outputs/campaign}
RUNS=${RUNS:-runs}
TRAIN=${TRAIN:-train=ppo}
mkdir -p "$OUT"
for job in $JOBS; do
    experiment=${job%%:*}
    seed=${job##*:}
    name=${experiment}_stiff30M_s${seed}
    rm -rf "$OUT/$name"
    echo "$name: $(date -u +%FT%TZ), log $OUT/$name.log"
    python tools/park_run.py train "$RUNS/$name" "$OUT/$name" +experiment="$experiment" $TRAIN seed="$seed" \
        >> "$OUT/$name.log" 2>&1
done
echo "every run is parked at its budget: ship each (tools/ship_policy.py runs/NAME NAME --tag campaign), then tools/reproduce.sh"
