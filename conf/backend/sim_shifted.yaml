# The stand-in for the real robot (fine-tuning target / sim-to-"real" shift), same PyBullet backend
# with the things a real cell gets wrong: ball aerodynamics, command transport delay, weaker/stiffer
# drives, a livelier net and noisier, later perception. Every value is an assumption (no public
# figure); sweep them. Use: python -m harness controller=bgs backend=sim_shifted
defaults:
  - base_sim
  - _self_
name: sim_shifted
physics_rate_hz: 600.0
gui: false
pd_delay_s: 0.02            # 20 ms command transport delay before the PD loop (paper footnote 1)
position_gain: 0.25
velocity_gain: 1.0
torque_scale: 2.5           # a little softer than sim's 3.0
pocket_restitution_min: 0.05  # a livelier net than sim's [0, 0.1]
pocket_restitution_max: 0.2
pocket_friction: 0.7
rolling_friction: 0.002
arm_restitution: 0.3
solver_iterations: 30
drag_scale: 1.3             # 30 % more aerodynamic force than the nominal lacrosse ball
perception:
  perfect: false
  noise_scale: 2.0          # twice the stereo noise
  latency_s: 0.012          # 12 ms capture -> estimate (sim: 6 ms)
  latency_jitter_s: 0.003
  dropout_prob: 0.05
