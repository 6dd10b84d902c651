# Hybrid switch-over controller (paper Sec. 6): SQP plans and drives the intercept; at the switch
# the BGS policy (controller.checkpoint) takes over the final approach; at the catch the cradling
# primitive (harness.cradle, SQP's own) takes over from the policy.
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
switch_distance_m: 0.5   # m: (distance / either / both rules) the ball this close to the head
require_plan: true       # only once SQP has adopted a plan
min_measurements: 5
signal_horizon_s: 1.0
# the catch: the cradle takes over from the policy at the pocket sensor's first reading or
# cradle_lead_s before the predicted closest approach (never: the policy cradles; it bounced
# 49/50 mechanical throws out on the credible world, docs/tuning.md)
cradle_on: contact
cradle_lead_s: 0.04        # s: the servo's 40 ms dead time (conf/backend/sim.yaml), pre-compensated
# the cradle's parameters are the intercept phase's (one source: conf/controller/sqp.yaml)
cradle_t_s: ${.intercept.cradle_t_s}
cradle_k_v: ${.intercept.cradle_k_v}
cradle_k_w: ${.intercept.cradle_k_w}
cradle_v_c: ${.intercept.v_c}
cradle_damping: ${.intercept.cradle_damping}
cradle_acc_scale: ${.intercept.acc_scale}
