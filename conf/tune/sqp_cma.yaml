# @package _global_
# Tune SQP on the credible world (mesh pocket, servo with 40 ms dead time; the defaults) with
# CMA-ES: cost weights (w_p, w_v, lambda, v_c: NLP parameters, one compiled solver for every
# candidate), timing (command lead: the paper's footnote 1 pre-compensation of low-level delays;
# re-plan stop) and the cradle (slow-down time, velocity gain), catch objective, mechanical thrower.
#   python -m harness.tune tune=sqp_cma
defaults:
  - override /controller: sqp

controller:
  latency_mode: paper      # the study's planner timing (drawn per solve from the trial's own
                           # stream: rollouts still replay bit for bit)

tune:
  strategy: cma
  cma:
    sigma0: 0.2           # a fifth of each parameter's range (the search box is the unit cube)
    popsize: 8
    seed: 1
  objective:
    kind: catch           # SQP drops ~13 % of mechanical throws here (bounce-outs): count catches
  tunable:
    _target_: controllers.sqp.tunable.SQPTunable
    params: [w_p, w_v, lam, v_c, command_lead_s, replan_stop_s, cradle_t_s, cradle_k_v]
    bounds:
      command_lead_s: [0.0, 0.1]   # up to the servo's dead time + its loop lag
      replan_stop_s: [0.085, 0.3]  # >= the paper-mode plan latency budget (paper_lookahead_s)
  seed: 2000
  iterations: 20
  throws_per_candidate: 8 # common random numbers: the whole population sees the same 8 throws
  eval_every: 5
  eval_trials: 100
  n_workers: 2
