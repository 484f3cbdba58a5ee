#!/usr/bin/env bash
# Training on 2 collector processes against 1 collector on this machine:
#   bench     the train benchmark of 2 collectors (multiprocess, in-process scenes each) beside 1 collector with 2
#             scene workers, alternately in one run (bench.reference) -> results/bench_2_vs_1.json
#   learning  train=quick, seeds SEEDS (default 0 1 2), on 2 collectors, parked in runs/collectors2_quick_s<seed>
#             (a run parked part-way is resumed), evaluated on the first 500 of controller_3mm, against the
#             1-collector runs of the learner cross-check (crosscheck_torchrl_s<seed>, the same config on the local
#             collector) -> results/learning.md (compare.py)
#   experiments/collector_scaling/run.sh [bench|learning|all (default)]
# A variant: VARIANT=NAME EXTRA="OVERRIDES" trains runs/collectors2_quick_<NAME>_s<seed> with those overrides added,
# against the cross-check's variant of the same name (torchrl_<NAME>_s<seed>), e.g.
#   VARIANT=f64 EXTRA=train.obs_stats_dtype=float64 SEEDS=0 experiments/collector_scaling/run.sh learning
# Without one, both sides keep the float32 observation statistics the recorded runs used.
set -euo pipefail
cd "$(dirname "$0")/../.."
WHAT=${1:-all}
RES=${RES:-experiments/collector_scaling/results}
OUT=${OUT:-outputs/collector_scaling}
RUNS=${RUNS:-runs}
TRAIN=${TRAIN:-train=quick}   # a smoke test: TRAIN="train=tiny" EVAL_N=2 RUNS=... RES=... OUT=...
REF=${REF:-experiments/learner_crosscheck/results}   # the cross-check's 1-collector runs: torchrl_s<seed>/controller_3mm
SEEDS=${SEEDS:-0 1 2}
TWO=(train.collector.backend=multiprocess train.collector.num_collectors=2 env.num_workers=0)
BASE=train.obs_stats_dtype=float32   # as the recorded runs of both sides were trained; EXTRA comes after and wins
mkdir -p "$RES" "$OUT"
if [ "$WHAT" != learning ]; then
    python -m bookrl.bench bench.mode=train "${TWO[@]}" \
        'bench.reference=["train.collector.backend=local","train.collector.num_collectors=1","env.num_workers=2"]' \
        hydra.run.dir="$OUT/bench" > "$OUT/bench.log" 2>&1
    tail -1 "$OUT/bench.log" > "$RES/bench_2_vs_1.json"
fi
for seed in $([ "$WHAT" != bench ] && echo $SEEDS); do
    name=collectors2_quick${VARIANT:+_$VARIANT}_s$seed
    rm -rf "$OUT/$name"   # one chunk: trains, resumes or skips runs/NAME; parked short of its budget, it exits 3
    python tools/park_run.py train "$RUNS/$name" "$OUT/$name" +experiment=residual $TRAIN seed="$seed" "${TWO[@]}" \
        $BASE ${EXTRA:-} >> "$OUT/$name.log" 2>&1
    dest=$RES/$name/controller_3mm
    if [ ! -f "$dest/summary.json" ]; then
        python tools/park_run.py unpark "$RUNS/$name" "$OUT/$name.eval" --force > /dev/null
        python -m bookrl.evaluate +experiment=residual checkpoint="$OUT/$name.eval/checkpoints/last.pt" \
            eval.bank=controller_3mm eval.n="${EVAL_N:-500}" eval.progress=false hydra.run.dir="$OUT/$name.eval_run" \
            > "$OUT/$name.evaluate.log" 2>&1
        mkdir -p "$dest"
        cp "$OUT/$name.eval_run/summary.json" "$OUT/$name.eval_run/results.csv" "$dest/"
        sed -i "s#\"$(pwd)/#\"#g" "$dest/summary.json"   # repository-relative paths
    fi
done
[ "$WHAT" = bench ] || python experiments/collector_scaling/compare.py "$RES" "$REF"
