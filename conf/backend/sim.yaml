# PyBullet backend (sim/backend.py). DIRECT mode unless gui=true.
# Schema and the one source of every default: sim.backend.SimConfig and the dataclasses it nests
# (perception: sim.stereo.PerceptionConfig, actuator: sim.servo.ActuatorConfig, joint_sensor and
# proximity: sim.sensors.JointSensorConfig / ProximityConfig, net: sim.net.NetConfig); each
# validate() names backend.<key> with its range. Override on the command line, e.g.
# backend.net.model=rigid; conf/backend/sim_shifted.yaml composes on the same schema.
defaults:
  - /_schema/backend/sim@_here_
  - _self_
name: sim
# Keys, with the source or assumption behind each default:
#   physics_rate_hz         whole multiple of the 75 Hz control rate (600 or 900)
#   gui                     open the PyBullet window (real-time pacing)
#   pd_delay_s              command transport delay before the PD loop (paper footnote 1)
#   position_gain, velocity_gain   PyBullet POSITION_CONTROL gains (actuator.model=pd)
#   torque_scale            x URDF effort limits: stands in for gearbox stiffness (sim/backend.py)
#   pocket_restitution_min, pocket_restitution_max   per-trial uniform draw (trial's own random stream)
#   pocket_friction, rolling_friction, arm_restitution
#   solver_iterations       Bullet's constraint solver iterations per step
#   drag_scale              x the aerodynamic force (sim_shifted changes it)
#   fast_flight             speed path (servo arm, on): the ball stepped without the robot's world while it surely
#                           cannot reach the robot; 1.6-1.9x the full step, the same outcomes, floats differ at round-off
#   reuse_world             reset the loaded world between trials instead of reloading it (bit-identical; on)
# perception (sim/stereo.py):
#   perfect                 true: the estimate is the ground truth (debugging)
#   The world's rig draws its noise from disparity_sigma_px x noise_scale; the filter is told only
#   its own error model (parameters.md: 6.4 / 1.6 mm at 4 m, range-scaled):
#   filter_depth_sigma_m, filter_lateral_sigma_m, filter_reference_depth_m
#   image_width_px, image_height_px   the sensor (the paper's Ximea MQ013CG-ON, 1280 x 1024): the field of
#                           view, both cameras must image the ball (0 = unlimited)
#   rate_hz, latency_s, latency_jitter_s, random_phase, focal_px, baseline_m, rig_*, dropout_prob,
#   outlier_prob, outlier_sigma_m, noise_scale, and the EKF's process_accel_sigma, gate_chi2,
#   filter_model, init_frames, max_rejects: sources in PerceptionConfig's field comments
# actuator (sim/servo.py): the arm's drives. pd: PyBullet position motors with the gains above (their
#   stiffness grows with physics_rate_hz); servo: an industrial servo under EGM, step-independent
#   (reference -> dead time -> critically damped loop -> limits -> joints written kinematically;
#   pd_delay_s, position_gain, velocity_gain, torque_scale then have no effect).
#   model                   pd (legacy PyBullet motors) | servo (default)
#   dead_time_s             assumption: low end of the 40-80 ms EGM users report end to end
#   bandwidth_hz            assumption: industrial position loops 5-20 Hz (EGM's filter: 20 Hz)
#   velocity_feedforward    EGM speed reference used in full
#   tick_hz                 the servo's own integration tick (not a physical claim)
#   acceleration_limit_scale   x robot.yaml acceleration limits (assumptions there)
#   jerk_limit_scale        x robot.yaml jerk limits (assumption there: full acceleration in 0.1 s)
#   contact_mass_scale      link masses in PyBullet x this: impacts meet a near-rigid geared arm
# joint_sensor (sim/sensors.py): joint feedback. ideal: exact state at the tick; encoder: EGM feedback.
#   model                   ideal (exact state) | encoder (default)
#   period_s                EGM feedback cycle (250 Hz)
#   latency_s               assumption: the paper's ~5 ms vision/joint data processing
#   position_sigma          rad | m, assumption (encoder-level)
#   velocity_sigma          rad/s | m/s, assumption
#   random_phase            the robot's feedback clock runs free of the release
# proximity (sim/sensors.py): the pocket's proximity sensor (volume: robot.yaml proximity_sensor_volume).
#   model                   truth (ground-truth pocket flag) | sensor (default)
#   rate_hz                 assumption
#   latency_s               assumption: switch response + IO transport
#   false_negative_prob     per sample with the ball in view, assumption ("reliably detects")
# net (sim/net.py): the pocket. rigid: the dead bucket above (pocket_restitution_*, pocket_friction);
#   mesh: a compliant mesh on the rigid frame (harness/assets/robot.urdf link lacrosse_frame;
#   opening, tie line and 65 mm rest depth from robot.urdf/robot.yaml). No published figure for
#   a mesh pocket's response exists (parameters.md): every mesh value is an ASSUMPTION, chosen
#   before any catch rate was measured (hunt_crossley excepted: see its line);
#   benchmarks/net_response.py measures what they give (static head, centre; re-measure after a change).
#   model                   rigid (legacy dead bucket) | mesh (default)
#   stiffness_n_per_m       at the pocket centre: a 5.5 m/s ball sinks ~26 mm ("a stroke of a few cm", parameters.md)
#   stiffening_per_m2       k delta (1 + s delta^2): stiffness doubles at 40 mm as the strings straighten
#   damping_n_s_per_m       linear normal damping (zeta 0.09 at the centre): the low-speed limit of restitution
#   hunt_crossley_n_s_per_m2   lam delta rate. Calibrated, not documented: the a-priori 1000 (static-head
#                           e 0.30 at 5.5 m/s) let the paper's SQP catch 0/40 mechanical throws, against
#                           its 80-85 % on a real head; 3000 is the one value for every condition (SQP with
#                           the paper's planner timing, 40 mechanical throws: 0/40 at 1000, 34/40 at 3000;
#                           README Results)
#   edge_stiffness_max_ratio   cap of the string-tension stiffness rise toward the tie line
#   friction                rubber ball on nylon mesh (assumption; rubber on textiles ~0.5-0.8)
#   slip_damping_n_s_per_m  regularisation of sticking: slip time constant ~1.4 ms (numerical)
#   rolling_resistance      ~ sqrt(sinkage / diameter) for a ball sunk ~0.7 mm in a soft bed (assumption)
#   spin_damping_n_m_s      regularisation of the rolling resistance, time constant ~6 ms (numerical)
#   frame_restitution       moulded nylon frame: a bit below the ball's 0.77-0.84 on concrete (assumption)
#   frame_friction          the frame link's coefficient (assumption: rubber on smooth moulded plastic); PyBullet multiplies
#                           it by the ball's 0.8, so the ball-frame pair has 0.8 x this (0.4 at the default 0.5)
#   substep_hz              internal rate of the mesh contact: restitution within 0.6 % at 600 / 1200 / 2400 Hz
