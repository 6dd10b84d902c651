# Lacrosse ball (parameters.md): 62.7-64.7 mm, 140-149 g, C_D ~0.47-0.5, restitution 0.77-0.84.
defaults:
  - /_schema/ball@_here_
  - _self_
name: lacrosse
mass_kg: 0.145
radius_m: 0.0318
drag_coefficient: 0.48
lift_scale: 1.0
air_density: 1.2
restitution: 0.80
# The world's ball per trial (sim backend, trial's own random stream): uniform draws around the
# nominal values above, which are all the estimator and the drag predictor know.
variation:
  drag_coefficient_min: 0.47   # parameters.md: C_D ~0.47-0.5
  drag_coefficient_max: 0.5
  lift_scale_min: 0.5           # assumption: the C_L fit is a tennis-ball fit; +-50 % for this ball
  lift_scale_max: 1.5
