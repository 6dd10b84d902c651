# @package _global_
# The same task as sqp_cma (SQP weights + timing, catch objective, mechanical thrower) with BGS,
# for the CMA-ES vs BGS comparison at equal episode budgets (8 candidates x 4 throws / iteration).
#   python -m harness.tune tune=sqp_bgs
defaults:
  - override /controller: sqp

controller:
  latency_mode: modelled   # every solve charged modelled_solve_s: rollouts replay bit for bit

tune:
  strategy: bgs
  bgs:
    sigma: 0.05           # search coordinates: 5 % of each parameter's range
    step_size: 0.02
    num_directions: 4     # 4 antithetic pairs = 8 candidates, as CMA-ES's popsize 8
    top_k: 4
    seed: 1
  objective:
    kind: reward
  tunable:
    _target_: controllers.sqp.tunable.SQPTunable
    params: [w_p, w_v, lam, v_c, command_lead_s, replan_stop_s]
  seed: 2000
  iterations: 20
  throws_per_candidate: 4
  eval_every: 5
  eval_trials: 50
  n_workers: 2
