# @package _global_
# The paper's simulated comparison (its Figures 2-3 and the hand-lob result), in one sweep:
#   python -m harness -m +experiment=paper [trials=N] [hydra/launcher=joblib]
#   python -m reports multirun/paper
# hold, sqp, sqp_tuned (CMA-ES on the credible world), bgs, the hybrid (SQP intercept -> BGS policy
# -> cradle) and hybrid_tuned (its tuned hand-overs) x (mechanical, slow, fast, hand lob, yaw sweep -9.5 .. 8 deg). 200 throws per
# condition give Clopper-Pearson 95% half-widths of <= 5% at rates >= 85% (7% at 50%).
sweep_name: paper
trials: 200
hydra:
  sweeper:
    params:
      controller: hold,sqp,sqp_tuned,bgs,hybrid,hybrid_tuned
      thrower: mechanical,slow,fast,hand_lob,yaw_m9.5,yaw_m8,yaw_m6,yaw_m3,yaw_0,yaw_3,yaw_6.3,yaw_8
