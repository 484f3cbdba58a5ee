# @package _global_
# The deployment conditions of +experiment=deployment with a settled grasp and a margin over the base board's
# front edge (experiments/deployment/results/settle.md), for the shipped deployment policy and for the policy
# fine-tuned under these conditions (experiments/deployment/results/margin_finetune.md):
#   python -m bookrl.evaluate +experiment=deployment_margin checkpoint=policies/deployment_margin_xarm7_ft508k.pt
#   python -m bookrl.evaluate +experiment=deployment_margin checkpoint=... eval.bank=deploy_xarm7_3p84mm
# What changes, and why (each measured on both deployment banks):
# - the episode starts with the book grasped and at rest in the hand (the SPEC's start; the hardware's calibrated
#   grasp is that of a squeezed book), not with the fingers just touching;
# - the book is held 5 mm above the board, not 2: the leading bottom edge otherwise reaches the board's front edge
#   0.7-1.4 mm below its top (the in-hand slip of the first steps, which from_tcp cannot see, tips the book), catches
#   it, and the book turns out of the hand: the early lost grasps;
# - the paper's fusion, no forward gate: with that margin the early push no longer catches the edge, and the gate
#   kept the residual from holding the book where it learned to (it stalls 18-19 % of the conditions, short of the
#   mouth);
# - the stuck release (experiments/deployment/results/stuck_release.md);
# - the release floor: the policy may delay the nominal's release but not bring it before the nominal's release
#   depth (115 mm); of the books it let go at 105-113 mm 86-88 % were seated, of those from 113 mm on 99 %
#   (experiments/deployment/results/release_floor.md; settle.md's rows were measured before it: add
#   env.control.release_floor=false to reproduce them).
defaults:
  - deployment
  - _self_

env:
  grasp:
    settle_s: 0.25
    hover_m: 0.005
  control:
    forward_gate: false
    release_floor: true
    stuck_release:
      enabled: true
