# Hybrid switch-over controller (paper Sec. 6): SQP plans and drives the intercept; at the switch
# the BGS policy (controller.checkpoint) takes over the final approach and the cradle.
# Schema: controllers.hybrid.HybridConfig. The phases are the sqp and bgs options composed here
# (override their fields as controller.intercept.<field> / controller.policy.<field>).
defaults:
  - /_schema/controller/hybrid@_here_
  - /controller@intercept: sqp
  - /controller@policy: bgs
  - _self_
name: hybrid
checkpoint: controllers/bgs/checkpoints/bgs_sim.npz
policy:
  checkpoint: ${..checkpoint}   # one source: the hybrid's checkpoint (fingerprinted in the config hash)
switch_rule: time        # time | distance | either | both
switch_time_s: 0.05      # s: switch when the predicted closest approach of the ball is this close
                         # (16/50 caught on mechanical vs 6/50 at 0.15 s: docs/tuning.md)
switch_distance_m: 0.5   # m: (distance / either / both rules) the ball this close to the head
require_plan: true       # only once SQP has adopted a plan
min_measurements: 5
signal_horizon_s: 1.0
