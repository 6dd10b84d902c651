# @package _global_
# Contextual SQP: a linear-sigmoid policy maps the early ball state (predicted intercept y, z,
# time to it, speed) to SQP/cradle parameters once per throw; its 25 weights trained with BGS.
#   python -m harness.tune tune=contextual_sqp
defaults:
  - override /controller: sqp

controller:
  latency_mode: modelled   # every solve charged modelled_solve_s: rollouts replay bit for bit

tune:
  strategy: bgs
  bgs:
    sigma: 0.3            # in the policy's pre-sigmoid units
    step_size: 0.05
    num_directions: 4
    top_k: 4
    seed: 1
  objective:
    kind: reward
  tunable:
    _target_: controllers.sqp.contextual.ContextualSQPTunable
    params: [w_p, w_v, lam, v_c, cradle_t_s]
  seed: 2000
  iterations: 20
  throws_per_candidate: 4   # CRN: both signs of a direction see the same 4 throws
  eval_every: 5
  eval_trials: 50
  n_workers: 2
