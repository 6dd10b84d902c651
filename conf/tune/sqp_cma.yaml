# @package _global_
# Tune SQP's cost weights (w_p, w_v, lambda, v_c: NLP parameters, one compiled solver for every
# candidate) and timing (command lead, re-plan stop) with CMA-ES on the mechanical thrower.
#   python -m harness.tune tune=sqp_cma
defaults:
  - override /controller: sqp

controller:
  latency_mode: modelled   # every solve charged modelled_solve_s: rollouts replay bit for bit

tune:
  strategy: cma
  cma:
    sigma0: 0.2           # a fifth of each parameter's range (the search box is the unit cube)
    popsize: 8
    seed: 1
  objective:
    kind: reward          # the paper's sim reward (dense; "catch" saturates while SQP catches every throw)
  tunable:
    _target_: controllers.sqp.tunable.SQPTunable
    params: [w_p, w_v, lam, v_c, command_lead_s, replan_stop_s]
  seed: 2000
  iterations: 20
  throws_per_candidate: 4 # common random numbers: the whole population sees the same 4 throws
  eval_every: 5
  eval_trials: 50
  n_workers: 2
