# @package _global_
# The same task as sqp_cma (credible world, SQP weights + timing + cradle, catch objective,
# mechanical thrower) with BGS, for the CMA-ES vs BGS comparison at equal episode budgets
# (8 candidates x 8 throws per iteration, the same held-out evaluations).
#   python -m harness.tune tune=sqp_bgs
defaults:
  - override /controller: sqp

controller:
  latency_mode: paper      # as sqp_cma

tune:
  strategy: bgs
  bgs:
    sigma: 0.05           # search coordinates: 5 % of each parameter's range
    step_size: 0.02
    num_directions: 4     # 4 antithetic pairs = 8 candidates, as CMA-ES's popsize 8
    top_k: 4
    seed: 1
  objective:
    kind: catch
  tunable:
    _target_: controllers.sqp.tunable.SQPTunable
    params: [w_p, w_v, lam, v_c, command_lead_s, replan_stop_s, cradle_t_s, cradle_k_v]
    bounds:
      command_lead_s: [0.0, 0.1]
      replan_stop_s: [0.085, 0.3]
  seed: 2000
  iterations: 20
  throws_per_candidate: 8
  eval_every: 5
  eval_trials: 100
  n_workers: 2
