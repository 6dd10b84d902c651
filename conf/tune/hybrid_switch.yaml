# @package _global_
# Learn the hybrid's switch-over point (when the BGS policy takes over from SQP) with CMA-ES:
# the time-to-intercept and ball-head distance thresholds of the `either` rule.
#   python -m harness.tune tune=hybrid_switch
defaults:
  - override /controller: hybrid

controller:
  intercept:
    latency_mode: modelled  # SQP's solves charged modelled_solve_s: rollouts replay bit for bit
  switch_rule: either

tune:
  strategy: cma
  cma:
    sigma0: 0.25
    popsize: 6
    seed: 1
  objective:
    kind: reward
  tunable:
    _target_: controllers.hybrid.tunable.HybridSwitchTunable
    params: [switch_time_s, switch_distance_m]
  seed: 2000
  iterations: 15
  throws_per_candidate: 4
  eval_every: 5
  eval_trials: 50
  n_workers: 2
