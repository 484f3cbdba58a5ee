# @package _global_
defaults:
  - override /controller: ppo_only
