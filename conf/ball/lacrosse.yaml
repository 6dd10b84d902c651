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
