# Blackbox (BGS) policy: the two-tower CNN (3,255 parameters, paper sec. 4).
# Schema: controllers.bgs.BGSControllerConfig (validate() names controller.<field>).
# The composition root adds robot=load_robot() and predictor=Predictor(...) when instantiating.
defaults:
  - /_schema/controller/bgs@_here_
  - _self_
name: bgs
checkpoint: controllers/bgs/checkpoints/bgs_sim.npz  # written by BGS training
n_hist: 8                 # joint-position history (75 Hz ticks)
n_pred: 16                # predicted ball samples over [t, t + pred_horizon_s]
pred_horizon_s: 1.0
hist_channels: [8, 8]     # conv1d channels, tower 1
ball_channels: [16, 8]    # conv1d channels, tower 2
kernel_size: 3
hidden: 16
qd_scale: 1.0             # tanh output spans ±qd_scale·qd_max
obs_clip: 5.0             # normalised inputs clipped to ±obs_clip
inference: numpy          # numpy | jax (same numbers; numpy is faster per action)
