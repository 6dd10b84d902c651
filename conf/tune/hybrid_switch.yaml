# @package _global_
# Learn the hybrid's hand-overs on the credible world with CMA-ES: when the BGS policy takes over
# from SQP (time to the predicted closest approach, `time` rule) and how long before it the
# cradle takes over from the policy (servo dead-time pre-compensation).
#   python -m harness.tune tune=hybrid_switch
defaults:
  - override /controller: hybrid

controller:
  intercept:
    latency_mode: paper     # the study's planner timing (drawn from the trial's stream: replays)
  switch_rule: time

tune:
  strategy: cma
  cma:
    sigma0: 0.25
    popsize: 6
    seed: 1
  objective:
    kind: catch
  tunable:
    _target_: controllers.hybrid.tunable.HybridSwitchTunable
    params: [switch_time_s, cradle_lead_s]
  seed: 2000
  iterations: 6
  throws_per_candidate: 6
  eval_every: 3
  eval_trials: 50
  n_workers: 2
