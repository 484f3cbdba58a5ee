#!/usr/bin/env bash
# The honest-insertion measurements: the default (stiff) physics under the task verdict.
#   experiments/honest_insertion/run.sh train      # the two fine-tuning runs (about 30 min each alone on 2 cores)
#   experiments/honest_insertion/run.sh nominal    # the nominal on every bank below
#   experiments/honest_insertion/run.sh residual CKPT NAME [full]   # a residual on the comparison bank (+ the rest with 'full')
#   experiments/honest_insertion/run.sh curve RUN_DIR PARENT.pt   # every checkpoint of a run, first 100 conditions
#   experiments/honest_insertion/run.sh bench      # training cost per transition, stiff against env=soft, side by side
# Evaluations go to outputs/honest/CONTROLLER_BANK; collect.py tabulates them.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=outputs/honest
mkdir -p "$OUT"

ev() {  # ev NAME OVERRIDES...: one bookrl.evaluate run, skipped when its summary exists
  local name=$1; shift
  [ -f "$OUT/$name/summary.json" ] && return 0
  python -m bookrl.evaluate eval.progress=false "hydra.run.dir=$OUT/$name" "$@" > "$OUT/$name.log" 2>&1
}

case "${1:-}" in
  train)
    # fine-tune the soft-trained 10M residuals on the stiff model: 2M transitions each (12M in all per policy; constant
    # learning rate and no curriculum switch, so a run stopped at 2M of a longer schedule is the same run)
    for s in 2 0; do
      python -m bookrl.train +experiment=residual train=finetune "init_from=policies/residual_ppo10M_s$s.pt" "seed=$s" \
        train.total_frames=2000000 train.eval_every_frames=500000 train.checkpoint_every_frames=500000 \
        "hydra.run.dir=outputs/honest_ft10M_s$s"
    done ;;
  nominal)
    ev nominal_controller_3mm +experiment=nominal eval.bank=controller_3mm
    ev nominal_deploy_3p84mm +experiment=nominal eval.bank=deploy_3p84mm
    for c in 1 2 3 4 5; do ev "nominal_clearance_${c}mm" +experiment=nominal "eval.bank=clearance_${c}mm" eval.n=200; done
    for p in 0p0 0p5 1p0 1p5; do ev "nominal_perturbation_$p" +experiment=nominal "eval.bank=perturbation_$p" eval.n=200; done ;;
  residual)
    ckpt=$2; name=$3
    ev "${name}_controller_3mm" +experiment=residual "checkpoint=$ckpt" eval.bank=controller_3mm
    if [ "${4:-}" = full ]; then
      ev "${name}_deploy_3p84mm" +experiment=residual "checkpoint=$ckpt" eval.bank=deploy_3p84mm
      for c in 1 2 3 4 5; do ev "${name}_clearance_${c}mm" +experiment=residual "checkpoint=$ckpt" "eval.bank=clearance_${c}mm" eval.n=200; done
    fi ;;
  curve)
    # the training curve under both verdicts: every checkpoint of a fine-tuning run (and its parent) on the first
    # 100 conditions of controller_3mm
    run=$2; parent=$3; name=$(basename "$run")
    ev "curve_${name}_f0000000" +experiment=residual "checkpoint=$parent" eval.bank=controller_3mm eval.n=100
    for ck in "$run"/checkpoints/frames_*.pt; do
      f=$(basename "$ck" .pt); ev "curve_${name}_f${f#frames_00}" +experiment=residual "checkpoint=$ck" eval.bank=controller_3mm eval.n=100
    done ;;
  bench)
    # PPO batches end to end at the paper's sizes, stiff (the default: contact metrics on, for the verdict and the
    # overlap reward) and soft alternately, twice each; on an otherwise idle machine
    for r in 1 2; do
      python -m bookrl.bench bench.mode=train 2>/dev/null | tail -1 | sed "s/^/stiff $r: /"
      # the soft model as it was the default: the paper's verdict, so training measures no contacts
      python -m bookrl.bench bench.mode=train env=soft env.success.max_overlap_mm=null 2>/dev/null | tail -1 | sed "s/^/soft $r: /"
    done | tee "$OUT/bench_train.txt"
    # what the contact measurement the verdict needs costs: the same physics without it (the paper's verdict, no
    # overlap reward), side by side in one env benchmark
    python -m bookrl.bench env.num_envs=256 env.num_workers=2 bench.dynamic_steps=0 \
      'bench.reference=["env.success.max_overlap_mm=null","env.reward.overlap_per_mm=0"]' 2>/dev/null | tail -1 \
      | tee "$OUT/bench_env_contacts.txt" ;;
  *) echo "usage: $0 train | nominal | residual CKPT NAME [full] | curve RUN_DIR PARENT.pt | bench" >&2; exit 2 ;;
esac
