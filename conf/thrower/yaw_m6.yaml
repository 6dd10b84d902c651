# One point of the paper's yaw sweep (Figure 3 middle): the yaw thrower at -6 deg.
defaults:
  - yaw
  - _self_
yaw_deg: -6
