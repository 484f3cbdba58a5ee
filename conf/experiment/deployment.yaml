# @package _global_
# A residual for the real shelf: the xArm7 at the deployment rate, movable neighbour books,
# a different book every condition, and the book pose the hardware has (reconstructed from the measured
# TCP through the grasp transform of the hand-off: in-hand slip is invisible to the policy).
#   python -m bookrl.train +experiment=deployment
#   python -m bookrl.evaluate +experiment=deployment checkpoint=PATH            (deploy_xarm7_3mm)
#   python -m bookrl.evaluate +experiment=deployment checkpoint=PATH eval.bank=deploy_xarm7_3p84mm
# Curriculum (the shipped deployment policy): stage 0 is the Panda policy of the paper's protocol, trained at
# 60 Hz with fixed neighbours and the default book (policies/residual_ppo30M_s0.pt); then these conditions,
# broad start perturbations from the first batch:
#   python -m bookrl.train +experiment=deployment train=finetune init_from=policies/residual_ppo30M_s0.pt
# Why: from scratch here costs ~8x the Panda run per transition (20 Hz = 6 physics substeps per step, 22 movable
# neighbour bodies per scene: ~250-370 transitions/s on 2 cores against ~2,500), while the task structure the
# Panda policy learned (approach, release, seating) carries over and the new conditions need a correction of it.
defaults:
  - override /controller: residual
  - override /robot: xarm7

env:
  control_hz: 20             # the paper's hardware runs the policy at 20 Hz
  neighbours: dynamic        # real books shift under contact (the paper's named sim-to-real gap)
  book:
    randomize: true          # every condition draws its book from env.book.ranges ...
    max_hold_torque_per_mu_nm: 0.85  # ... among those the xArm7 gripper holds (bookrl.banks.XARM7_HOLD_LIMIT_NM)
  observation:
    book_pose: from_tcp      # what the hardware sees (bookrl/task/book_pose.py)
  control:
    forward_gate: true       # no forward push past the nominal's until the book is aligned, short of the mouth: the
                             # residual's early push drives the book into the base board's edge and out of the hand
                             # (experiments/deployment/results/slip.md, forward_gate.md; false = the paper's fusion)

train:
  eval_bank: deploy_xarm7_3mm

eval:
  bank: deploy_xarm7_3mm
