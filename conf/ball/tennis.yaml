# Tennis ball (parameters.md): 65.4-68.6 mm, 56-59.4 g, C_D 0.507 +- 0.024 free flight, e 0.73-0.76.
defaults:
  - /_schema/ball@_here_
  - _self_
name: tennis
mass_kg: 0.058
radius_m: 0.0335
drag_coefficient: 0.507
lift_scale: 1.0
air_density: 1.2
restitution: 0.75
# The world's ball per trial (sim backend, trial's own random stream): uniform draws around the
# nominal values above, which are all the estimator and the drag predictor know.
variation:
  drag_coefficient_min: 0.483   # parameters.md: 0.507 +- 0.024 free flight
  drag_coefficient_max: 0.531
  lift_scale_min: 0.8           # assumption: the C_L fit is a tennis-ball fit; +-20 % scatter about it
  lift_scale_max: 1.2
