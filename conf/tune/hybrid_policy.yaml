# @package _global_
# Fine-tune the hybrid's policy phase where the hybrid uses it: after SQP hands over, for the
# final approach up to the cradle's take-over (BGS on the policy's 3,255 weights, from
# controller.checkpoint). The switch is 0.15 s before the predicted closest approach so the
# phase outlasts the servo's 40 ms dead time (at the hybrid's default 0.05 s with the cradle
# 0.04 s before it, the policy drives ~1 tick). Not yet run on the credible world.
# The best checkpoint (best.npz) is a controller.checkpoint for controller=hybrid.
#   python -m harness.tune tune=hybrid_policy
defaults:
  - override /controller: hybrid

controller:
  intercept:
    latency_mode: modelled  # SQP's solves charged modelled_solve_s: rollouts replay bit for bit
  switch_rule: time
  switch_time_s: 0.15

tune:
  strategy: bgs
  bgs:
    sigma: 0.005          # the policy's own training scale (conf/train.yaml)
    step_size: 0.001
    num_directions: 8
    top_k: 4
    seed: 1
  objective:
    kind: reward
  tunable:
    _target_: controllers.hybrid.tunable.HybridPolicyTunable
    policy_tunable:
      _target_: controllers.bgs.tunable.policy_from_checkpoint
  seed: 2000
  iterations: 20
  throws_per_candidate: 1   # CRN: both signs of a direction see the same throw
  eval_every: 5
  eval_trials: 50
  n_workers: 2
