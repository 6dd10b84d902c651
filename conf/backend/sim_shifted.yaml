# The stand-in for the real robot (fine-tuning target / sim-to-"real" shift), same PyBullet backend
# with what a real cell gets wrong and the simulator's nominal models do not know: ball
# aerodynamics (wind-tunnel drag), a slower servo with more dead time, timing jitter and dropouts
# in perception, noisier joint data, a less reliable proximity sensor (the net's
# material is sim's). Calibrated for issue 9 (benchmarks/shifted_calibration.sh, seed 101, a
# ledger no study uses): the values with a source are the source's; of the assumptions, the
# stereo rig's noise went from an undocumented 2x to the documented 0.5 px (parameters.md) and
# the perception / joint-data latency to the paper's ~5 ms, which moved SQP's mechanical rate from
# 54 % to 78 % (hand lobs 80 %); nothing is set per thrower condition. What each difference from sim
# costs SQP: README "Results" (benchmarks/shifted_ablation.sh). It does not reach the paper's real
# figures (SQP mechanical 80-85 %, hand lobs 68.9 %) and no documented value does: every probed
# world is on docs/calibration/calibration_map.png (benchmarks/calibration_map.py).
# Use: python -m harness controller=bgs backend=sim_shifted
defaults:
  - /_schema/backend/sim@_here_
  - _self_
name: sim_shifted
physics_rate_hz: 600.0
gui: false
pd_delay_s: 0.02            # actuator.model=pd only: 20 ms transport delay before the PD loop (paper footnote 1)
position_gain: 0.25
velocity_gain: 1.0
torque_scale: 2.5           # actuator.model=pd only: a little softer than sim's 3.0
pocket_restitution_min: 0.05  # net.model=rigid only: a livelier bucket than sim's [0, 0.1]
pocket_restitution_max: 0.2
pocket_friction: 0.7
rolling_friction: 0.002
arm_restitution: 0.3
solver_iterations: 30
drag_scale: 1.3             # C_D 0.62 vs the filter's 0.48: wind-tunnel C_D 0.6-0.7 (parameters.md) vs free flight
perception:
  perfect: false
  noise_scale: 1.0          # the rig: 0.5 px disparity noise (parameters.md; calibration: 2.0 gave SQP 54 %)
  filter_depth_sigma_m: 0.0064    # the filter's own model: 6.4 / 1.6 mm at 4 m (parameters.md)
  filter_lateral_sigma_m: 0.0016
  filter_reference_depth_m: 4.0
  latency_s: 0.005          # capture -> estimate: the paper's ~5 ms vision processing (calibration: 12 ms before)
  latency_jitter_s: 0.003   # assumption: uniform 0-3 ms extra per frame (sim: none)
  dropout_prob: 0.05        # assumption: a detector in a lab, not a clean render (sim: 2 %)
actuator:                   # sim/servo.py; every value an assumption, see sim.yaml
  model: servo                 # pd (legacy PyBullet motors) | servo
  dead_time_s: 0.060        # the middle of the 40-80 ms end-to-end lag EGM users report (sim: the low end, 40 ms)
  bandwidth_hz: 8.0         # assumption: a slower loop than sim's 10 Hz (industrial position loops 5-20 Hz)
  velocity_feedforward: 1.0
  tick_hz: 1000.0
  acceleration_limit_scale: 1.0
  jerk_limit_scale: 1.0
  contact_mass_scale: 100.0
joint_sensor:               # sim/sensors.py
  model: encoder              # ideal (exact state) | encoder
  period_s: 0.004
  latency_s: 0.005          # the paper's ~5 ms joint-data processing (calibration: 8 ms before)
  position_sigma: 2.0e-05   # assumption: twice sim's encoder-level noise
  velocity_sigma: 2.0e-03
  random_phase: true
proximity:                  # sim/sensors.py
  model: sensor              # truth (ground-truth pocket flag) | sensor
  rate_hz: 500.0
  latency_s: 0.006          # sim: 4 ms
  false_negative_prob: 0.005  # a less reliable sensor than sim's 0.1 %
net:
  # The pocket (sim/net.py). rigid: the dead bucket above (pocket_restitution_*, pocket_friction);
  # mesh: a compliant mesh on the rigid frame (harness/assets/robot.urdf link lacrosse_frame;
  # opening, tie line and 65 mm rest depth from robot.urdf/robot.yaml). No published figure for
  # a mesh pocket's response exists (parameters.md): every mesh value below is an ASSUMPTION,
  # chosen before any catch rate was measured (hunt_crossley excepted: see its line).
  # Same material as sim.yaml until the calibration of issue 9 sets sim_shifted's own.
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
  frame_friction: 0.5             # the frame link's (assumption); the ball-frame pair: x the ball's 0.8 = 0.4
  substep_hz: 4800.0              # internal rate of the mesh contact: restitution within 0.6 % at 600 / 1200 / 2400 Hz
