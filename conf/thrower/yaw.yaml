# Distribution shift (ii): the mechanical thrower at yaw angles -9.5 .. 8 deg (paper; training
# range -6 .. 6.3). Sweep it at fixed angles with thrower.yaw_deg=-9.5,-8,...,8 (yaw_deg
# overrides the range; direction noise yaw_std_deg still applies). Left unset (nan), it draws
# plain-uniformly over the whole sweep range. All else as mechanical.yaml.
# Note: every yaw_deg shares the thrower name "yaw", so trial i uses the same random draws at
# every angle (paired across the sweep); records must key on yaw_deg too.
defaults:
  - /_schema/thrower@_here_
  - _self_
name: yaw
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
yaw_min_deg: -9.5
yaw_max_deg: 8.0
yaw_deg: .nan            # set (e.g. thrower.yaw_deg=-9.5) to fix the commanded yaw
right_fraction: -1.0     # plain uniform over the range when yaw_deg is unset
yaw_std_deg: 0.3
spin_mean_rps: 5.0       # + = backspin (rev/s)
spin_std_rps: 1.0
spin_axis_std_deg: 5.0
aim_height_m: .nan       # a machine does not aim
aim_height_std_m: 0.0
aim_x_m: 0.3
min_window_s: 0.04
replay_path: ""          # a run dir or CSV/Parquet of releases to replay instead (harness/recorded_throws.py)
