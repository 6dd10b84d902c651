# The paper's mechanical ball thrower: the training distribution.
# Paper: 3.9 m from the robot, 4.5 m/s horizontal at release (~5.5 m/s at the catch including
# the vertical component), yaw -6 .. 6.3 deg, biased 60/40 toward the robot's right (yaw < 0).
# Assumptions (no public figure; sweep them): release height 0.7 m and elevation 46 deg, chosen
# so that the lacrosse ball crosses x = 0.3 m at ~1.22 m (shoulder 1.04 m) at ~5.5 m/s after
# ~0.81 s (~0.88 s to x = 0); release noise (1 cm, 0.05 m/s, 0.4 deg, 0.3 deg) of a machine;
# ~5 rev/s backspin from the wheels.
defaults:
  - /_schema/thrower@_here_
  - _self_
name: mechanical
release_distance_m: 3.9
release_distance_std_m: 0.01
release_lateral_m: 0.0
release_lateral_std_m: 0.01
release_height_m: 0.7
release_height_std_m: 0.01
speed_mps: 4.5           # horizontal speed at release (m/s)
speed_std_mps: 0.05
elevation_deg: 46.0
elevation_std_deg: 0.4
yaw_min_deg: -6.0
yaw_max_deg: 6.3
yaw_deg: .nan            # set (e.g. thrower.yaw_deg=-9.5) to fix the commanded yaw
right_fraction: 0.6      # P(right side, yaw < 0); -1 = plain uniform over the range
yaw_std_deg: 0.3
spin_mean_rps: 5.0       # + = backspin (rev/s)
spin_std_rps: 1.0
spin_axis_std_deg: 5.0
aim_height_m: .nan       # a machine does not aim
aim_height_std_m: 0.0
aim_x_m: 0.3
min_window_s: 0.04
replay_path: ""          # a run dir or CSV/Parquet of releases to replay instead (harness/recorded_throws.py)
