# Baseline: hold the home pose for the whole trial.
defaults:
  - /_schema/controller/hold@_here_
  - _self_
name: hold
