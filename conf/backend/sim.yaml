# PyBullet backend (sim/backend.py). DIRECT mode unless gui=true.
defaults:
  - base_sim
  - _self_
name: sim
physics_rate_hz: 600.0      # whole multiple of the 75 Hz control rate (600 or 900)
gui: false
pd_delay_s: 0.0             # command transport delay before the PD loop (paper footnote 1)
position_gain: 0.25
velocity_gain: 1.0
torque_scale: 3.0           # x URDF effort limits: stands in for gearbox stiffness (sim/backend.py)
pocket_restitution_min: 0.0 # per-trial uniform draw (trial's own random stream)
pocket_restitution_max: 0.1
pocket_friction: 0.8
rolling_friction: 0.002
arm_restitution: 0.3
solver_iterations: 30
drag_scale: 1.0
perception:
  perfect: false            # true: the estimate is the ground truth (debugging)
actuator:
  # The arm's drives (sim/servo.py). pd: PyBullet position motors with the gains above (their
  # stiffness grows with physics_rate_hz); servo: an industrial servo under EGM, step-independent
  # (reference -> dead time -> critically damped loop -> limits -> joints written kinematically;
  # pd_delay_s, position_gain, velocity_gain, torque_scale then have no effect).
  model: pd                 # pd | servo (the lead flips the default)
  dead_time_s: 0.040        # assumption: low end of the 40-80 ms EGM users report end to end
  bandwidth_hz: 10.0        # assumption: industrial position loops 5-20 Hz (EGM's filter: 20 Hz)
  velocity_feedforward: 1.0 # EGM speed reference used in full
  tick_hz: 1000.0           # the servo's own integration tick (not a physical claim)
  acceleration_limit_scale: 1.0  # x robot.yaml acceleration limits (assumptions there)
  jerk_limit_scale: 1.0     # x robot.yaml jerk limits (assumption there: full acceleration in 0.1 s)
  contact_mass_scale: 100.0 # link masses in PyBullet x this: impacts meet a near-rigid geared arm
joint_sensor:
  # Joint feedback (sim/sensors.py). ideal: exact state at the tick; encoder: EGM feedback.
  model: ideal              # ideal | encoder (the lead flips the default)
  period_s: 0.004           # EGM feedback cycle (250 Hz)
  latency_s: 0.005          # assumption: the paper's ~5 ms vision/joint data processing
  position_sigma: 1.0e-05   # rad | m, assumption (encoder-level)
  velocity_sigma: 1.0e-03   # rad/s | m/s, assumption
  random_phase: true        # the robot's feedback clock runs free of the release
proximity:
  # The pocket's proximity sensor (sim/sensors.py; volume: robot.yaml proximity_sensor_volume).
  model: truth              # truth (ground-truth pocket flag) | sensor (the lead flips the default)
  rate_hz: 500.0            # assumption
  latency_s: 0.004          # assumption: switch response + IO transport
  false_negative_prob: 0.001  # per sample with the ball in view, assumption ("reliably detects")
