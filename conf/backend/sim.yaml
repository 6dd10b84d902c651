# PyBullet backend (sim/backend.py). DIRECT mode unless gui=true.
defaults:
  - /_schema/backend/sim@_here_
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
  # The world's rig draws its noise from disparity_sigma_px x noise_scale (sim/stereo.py); the
  # filter is told only its own error model (parameters.md: 6.4 / 1.6 mm at 4 m, range-scaled).
  filter_depth_sigma_m: 0.0064
  filter_lateral_sigma_m: 0.0016
  filter_reference_depth_m: 4.0
actuator:
  # The arm's drives (sim/servo.py). pd: PyBullet position motors with the gains above (their
  # stiffness grows with physics_rate_hz); servo: an industrial servo under EGM, step-independent
  # (reference -> dead time -> critically damped loop -> limits -> joints written kinematically;
  # pd_delay_s, position_gain, velocity_gain, torque_scale then have no effect).
  model: servo                 # pd (legacy PyBullet motors) | servo
  dead_time_s: 0.040        # assumption: low end of the 40-80 ms EGM users report end to end
  bandwidth_hz: 10.0        # assumption: industrial position loops 5-20 Hz (EGM's filter: 20 Hz)
  velocity_feedforward: 1.0 # EGM speed reference used in full
  tick_hz: 1000.0           # the servo's own integration tick (not a physical claim)
  acceleration_limit_scale: 1.0  # x robot.yaml acceleration limits (assumptions there)
  jerk_limit_scale: 1.0     # x robot.yaml jerk limits (assumption there: full acceleration in 0.1 s)
  contact_mass_scale: 100.0 # link masses in PyBullet x this: impacts meet a near-rigid geared arm
joint_sensor:
  # Joint feedback (sim/sensors.py). ideal: exact state at the tick; encoder: EGM feedback.
  model: encoder              # ideal (exact state) | encoder
  period_s: 0.004           # EGM feedback cycle (250 Hz)
  latency_s: 0.005          # assumption: the paper's ~5 ms vision/joint data processing
  position_sigma: 1.0e-05   # rad | m, assumption (encoder-level)
  velocity_sigma: 1.0e-03   # rad/s | m/s, assumption
  random_phase: true        # the robot's feedback clock runs free of the release
proximity:
  # The pocket's proximity sensor (sim/sensors.py; volume: robot.yaml proximity_sensor_volume).
  model: sensor              # truth (ground-truth pocket flag) | sensor
  rate_hz: 500.0            # assumption
  latency_s: 0.004          # assumption: switch response + IO transport
  false_negative_prob: 0.001  # per sample with the ball in view, assumption ("reliably detects")
net:
  # The pocket (sim/net.py). rigid: the dead bucket above (pocket_restitution_*, pocket_friction);
  # mesh: a compliant mesh on the rigid frame (harness/assets/robot.urdf link lacrosse_frame;
  # opening, tie line and 65 mm rest depth from robot.urdf/robot.yaml). No published figure for
  # a mesh pocket's response exists (parameters.md): every mesh value below is an ASSUMPTION,
  # chosen before any catch rate was measured (hunt_crossley excepted: see its line);
  # benchmarks/net_response.py measures what they give
  # (static head, centre; re-measure after a change).
  model: mesh                    # rigid (legacy dead bucket) | mesh
  stiffness_n_per_m: 2000.0       # at the pocket centre: a 5.5 m/s ball sinks ~26 mm ("a stroke of a few cm", parameters.md)
  stiffening_per_m2: 625.0        # k delta (1 + s delta^2): stiffness doubles at 40 mm as the strings straighten
  damping_n_s_per_m: 3.0          # linear normal damping (zeta 0.09 at the centre): the low-speed limit of restitution
  hunt_crossley_n_s_per_m2: 3000.0  # lam delta rate. Calibrated, not documented: the a-priori 1000 (static-head e 0.30 at 5.5 m/s) let the paper's SQP catch 0/40 mechanical throws, against its 80-85 % on a real head; 3000 is the one value for every condition (SQP with the paper's planner timing, 40 mechanical throws: 0/40 at 1000, 34/40 at 3000; README Results)
  edge_stiffness_max_ratio: 20.0  # cap of the string-tension stiffness rise toward the tie line
  friction: 0.6                   # rubber ball on nylon mesh (assumption; rubber on textiles ~0.5-0.8)
  slip_damping_n_s_per_m: 30.0    # regularisation of sticking: slip time constant ~1.4 ms (numerical)
  rolling_resistance: 0.1         # ~ sqrt(sinkage / diameter) for a ball sunk ~0.7 mm in a soft bed (assumption)
  spin_damping_n_m_s: 0.01        # regularisation of the rolling resistance, time constant ~6 ms (numerical)
  frame_restitution: 0.7          # moulded nylon frame: a bit below the ball's 0.77-0.84 on concrete (assumption)
  frame_friction: 0.5             # rubber on smooth moulded plastic (assumption)
  substep_hz: 4800.0              # internal rate of the mesh contact: restitution within 0.6 % at 600 / 1200 / 2400 Hz
