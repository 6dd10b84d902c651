# One point of the paper's yaw sweep (Figure 3 middle): the yaw thrower at -9.5 deg.
defaults:
  - yaw
  - _self_
yaw_deg: -9.5
