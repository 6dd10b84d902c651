# Distribution shift (iii): hand lobs by a person standing at the thrower's mark (paper: SQP
# 68.9% over 196 throws, blackbox 2.0% over 150). No public figures: every number below is an
# assumption -- sweep them.
# - Release: underhand lob from between hip and shoulder, 1.2 +- 0.12 m high; the person
#   stands 3.9 +- 0.2 m away and releases up to ~15 cm either side of the line of fire.
# - The person aims (aim_height_m set): launch angle 55 +- 5 deg (a higher arc than the
#   machine's 46 deg: apex ~2.5 m vs ~1.8 m), with the speed that would put the ball at
#   1.2 +- 0.3 m as it crosses x = 0.3 m. Resulting horizontal speed ~3.5 +- 0.35 m/s (lower and
#   more varied than the machine's 4.5 +- 0.05), ~6.2 m/s at the catch, ~1.13 s to x = 0.
#   (Independent speed/angle noise on a lob this steep would scatter the arrival by metres:
#   people's launch errors covary so that they still hit the target.)
# - Direction: aimed anywhere across -5 .. 5 deg, plus 2 deg of scatter; no left/right bias.
# - Spin: 8 +- 5 rev/s of mostly backspin, axis rolled by 30 deg (side spin): a hand imparts
#   more, and less regular, spin than the wheels.
defaults:
  - /_schema/thrower@_here_
  - _self_
name: hand_lob
release_distance_m: 3.9
release_distance_std_m: 0.2
release_lateral_m: 0.0
release_lateral_std_m: 0.15
release_height_m: 1.2
release_height_std_m: 0.12
speed_mps: 3.6           # unused while aiming (the nominal speed is solved from the aim)
speed_std_mps: 0.0       # no execution noise beyond aim_height_std_m
elevation_deg: 55.0
elevation_std_deg: 5.0
yaw_min_deg: -5.0
yaw_max_deg: 5.0
yaw_deg: .nan
right_fraction: -1.0     # plain uniform: no left/right bias
yaw_std_deg: 2.0
spin_mean_rps: 8.0       # + = backspin (rev/s)
spin_std_rps: 5.0
spin_axis_std_deg: 30.0
aim_height_m: 1.2
aim_height_std_m: 0.3
aim_x_m: 0.3
min_window_s: 0.04
replay_path: ""          # a run dir or CSV/Parquet of releases to replay instead (harness/recorded_throws.py)
