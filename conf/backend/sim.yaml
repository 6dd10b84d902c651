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
