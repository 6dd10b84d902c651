# Baseline: hold the home pose for the whole trial.
defaults:
  - base_hold
  - _self_
name: hold
