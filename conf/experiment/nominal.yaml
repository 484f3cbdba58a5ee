# @package _global_
defaults:
  - override /controller: nominal
