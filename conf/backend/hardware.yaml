# The real cell over ABB EGM (hardware/backend.py, docs/hardware.md), always inside the safety
# supervisor. `backend.emulated=true` starts the loopback emulators instead (the dry run):
#   python -m harness backend=hardware backend.emulated=true controller=sqp trials=20
defaults:
  - /_schema/backend/hardware@_here_
  - _self_
name: hardware
physics_rate_hz: 250.0      # the EGM rate; must equal 1 / egm.period_s
emulated: false
confirm: true               # typed confirmation before the first motion (never asked when emulated)
on_fault: continue          # continue (recover, next trial) | stop (end the job after a faulted trial)
home_speed_scale: 0.15      # homing at this fraction of the velocity limits
home_tolerance: 0.01        # rad | m
home_timeout_s: 20.0
release_timeout_s: 3.0      # fire -> the tracker's RELEASE frame
egm:
  bind_host: 0.0.0.0        # this PC (the UCdevice's Remote Address)
  port: 6510                # the UCdevice's Remote port number
  robot_host: 192.168.125.1 # the IRC5's service/LAN port; other senders are dropped
  period_s: 0.004           # 250 Hz
  command_stale_s: 0.030    # no 75 Hz command for this long -> hold
  watchdog_periods: 3       # feedback older than 3 EGM periods -> hold
  feedback_timeout_s: 0.050 # -> latched fault egm_feedback_lost
  anomaly_limit: 5          # late / out-of-order / duplicate / undecodable / wrong-source datagrams
  anomaly_window_s: 1.0     #   of one kind in this window -> latched fault
  connect_timeout_s: 5.0
tracker:
  bind_host: 0.0.0.0
  port: 6520
  source_host: 192.168.125.50  # assumption: the tracker PC
  stale_s: 0.050            # drop datagrams older than this on arrival
  lost_s: 0.25              # no datagram at all for this long -> fault tracker_lost
  clock_offset_ns: 0        # tracker clock - this PC's CLOCK_MONOTONIC (PTP-synced: 0)
  fuse: filter              # filter (harness EKF on the tracker's positions) | tracker (its own estimate)
  decode_limit: 5
sensor:
  url: /dev/ttyUSB0         # or socket://host:port, rfc2217://host:port
  baudrate: 115200
  lost_s: 0.1
  decode_limit: 5
thrower:
  host: 192.168.125.60      # assumption: the thrower's controller
  port: 6530
  ack_timeout_s: 0.5
rws:
  enabled: false            # start/stop RAPID over Robot Web Services
  url: http://192.168.125.1
  username: Default User
  password: robotics        # ABB's factory default: change it on a real cell
  timeout_s: 1.0
safety:
  limit_margin: 0.01        # positions 1 % of each range inside the URDF limits
  speed_scale: 1.0          # operator's speed scale on the URDF velocity limits
  workspace_x_min_m: -0.30  # head-origin box (world, m), checked by FK
  workspace_x_max_m: 1.00
  workspace_y_min_m: -1.60
  workspace_y_max_m: 1.60
  workspace_z_min_m: 0.30
  workspace_z_max_m: 2.00
  rail_travel_m: 0.90
emulator:
  dead_time_s: 0.0          # EGM servo dead time (EGM users measure 40-80 ms end to end; swept)
  bandwidth_hz: 12.0        # servo natural frequency (assumption)
  damping: 1.0
  comm_timeout_s: 0.1       # EGMSetupUC \CommTimeout of the emulated controller
  max_speed_deviation_dps: 1000.0
  tracker_rate_hz: 125.0
  tracker_latency_s: 0.006
  tracker_noise_m: 0.003
  tracker_dropout: 0.02
  release_jitter_m_s: 0.0
  seed: 0
