#!/usr/bin/env bash
# TorchRL's PPO against Stable-Baselines3's on this env: train=quick (3M transitions) for seeds 0-2 of each
# learner, each run parked in runs/crosscheck_<learner>_s<seed> when it ends (a run takes about 30 min alone on
# 2 cores; tools/park_run.py train skips the runs parked at their budget and resumes one parked part-way, so the
# script can be run again; SIGTERM to it parks the running one and stops the script), then every
# parked run evaluated on the first 500 of controller_3mm and all 512 of deploy_3p84mm (the deployment-matched
# bank), and compare.py's table and figure.
#   experiments/learner_crosscheck/run.sh [LEARNERS (default "torchrl sb3")] [SEEDS (default "0 1 2")]
# An ablation: VARIANT=NAME EXTRA="OVERRIDES" trains <learner>_NAME with those overrides added, e.g.
#   VARIANT=f64 EXTRA=train.obs_stats_dtype=float64 experiments/learner_crosscheck/run.sh torchrl
# Without one, torchrl keeps the float32 observation statistics its recorded runs used (sb3 is float64 either way).
set -euo pipefail
cd "$(dirname "$0")/../.."
LEARNERS=${1:-torchrl sb3}
SEEDS=${2:-0 1 2}
OUT=${OUT:-outputs/crosscheck}
RES=${RES:-experiments/learner_crosscheck/results}
RUNS=${RUNS:-runs}
TRAIN=${TRAIN:-train=quick}   # a smoke test: TRAIN="train=tiny env.num_workers=0" EVAL_N=2 RUNS=... RES=... OUT=...
BASE=train.obs_stats_dtype=float32   # torchrl: as its recorded runs were trained; EXTRA comes after and wins
mkdir -p "$OUT" "$RES"
for learner in $LEARNERS; do
    for seed in $SEEDS; do
        label=${learner}${VARIANT:+_$VARIANT}
        name=crosscheck_${label}_s${seed}
        base=""
        if [ "$learner" = torchrl ]; then base=$BASE; fi   # sb3's VecNormalize is float64 whatever the setting
        rm -rf "$OUT/$name"   # one chunk: trains, resumes or skips runs/NAME; parked short of its budget, it exits 3
        python tools/park_run.py train "$RUNS/$name" "$OUT/$name" +experiment=residual $TRAIN train.learner="$learner" \
            $base ${EXTRA:-} seed="$seed" >> "$OUT/$name.log" 2>&1
        for ev in "controller_3mm 500" "deploy_3p84mm 512"; do
            set -- $ev
            dest=$RES/${label}_s${seed}/$1
            [ -f "$dest/summary.json" ] && continue
            python tools/park_run.py unpark "$RUNS/$name" "$OUT/$name.eval" --force > /dev/null
            python -m bookrl.evaluate +experiment=residual checkpoint="$OUT/$name.eval/checkpoints/last.pt" \
                eval.bank="$1" eval.n="${EVAL_N:-$2}" eval.progress=false hydra.run.dir="$OUT/$name.$1" > "$OUT/$name.$1.log" 2>&1
            mkdir -p "$dest"
            cp "$OUT/$name.$1/summary.json" "$OUT/$name.$1/results.csv" "$dest/"
            sed -i "s#\"$(pwd)/#\"#g" "$dest/summary.json"   # repository-relative paths
        done
    done
done
python experiments/learner_crosscheck/compare.py "$RES" "$RUNS"
