# Robot parameters that a URDF cannot hold. Read by harness.robot.load_robot() together with
# robot.urdf (joint origins, axes, position/velocity/effort limits live ONLY in the URDF).
# Units: m, rad, s. Joint order everywhere: rail, a1..a6 (q[0] rail in m, q[1:7] in rad).
# Sources: /work/shared/reference/parameters.md; "assumption" = no public figure, sweep it.

head_link: head             # the lacrosse head frame (mouth centre), see robot.urdf

# Symmetric acceleration limits qdd_a (the paper's stage dynamics), m/s^2 (rail), rad/s^2 (arm).
acceleration_limits:
  rail: 25.0   # assumption: parameters.md gives 20-30 m/s^2 for the Festo belt-axis class
  a1: 20.0     # assumption: ABB publishes none; parameters.md range 15-25 rad/s^2 on A1-A3
  a2: 20.0     # assumption: as a1
  a3: 20.0     # assumption: as a1
  a4: 60.0     # assumption: parameters.md range 40-80 rad/s^2 on A4-A6
  a5: 60.0     # assumption: as a4
  a6: 60.0     # assumption: as a4

# Jerk limits, m/s^3 (rail), rad/s^3 (arm). Assumption: 10 x the acceleration limit per second,
# i.e. full acceleration is reached in 0.1 s (about 7 control ticks at 75 Hz). No public figure;
# used by the blackbox policy's jerk penalty and by limit filters, not by the SQP stage model.
jerk_limits:
  rail: 250.0  # assumption: 10 x 25
  a1: 200.0    # assumption: 10 x 20
  a2: 200.0    # assumption: 10 x 20
  a3: 200.0    # assumption: 10 x 20
  a4: 600.0    # assumption: 10 x 60
  a5: 600.0    # assumption: 10 x 60
  a6: 600.0    # assumption: 10 x 60

# Home / ready pose (assumption: chosen here). Rail centred; upper arm leaning 0.25 rad forward
# with the forearm level (a3 = -a2, so the elbow is bent ~90 deg); wrist bent a5 = +pi/2 so the
# flange and shaft point straight down; a6 = -pi/2 rolls the head so head y (into the pocket)
# is world -x: the pocket's mouth faces the thrower, like a goalie's stick.
# FK: head origin at (0.369, 0.0, 1.100) m, i.e. 0.37 m in front of the rail at about shoulder
# height (A2 axis at z = 1.04 m). Why this pose: all joints well inside their limits (a5 is
# 0.52 rad from its stop), far from the wrist (a5 = 0), elbow (arm stretched) and shoulder
# (wrist centre on the A1 axis) singularities, symmetric for left/right throws, and the arm
# sits above/behind the pocket so it does not shadow an incoming (descending) ball.
home:
  rail: 0.0
  a1: 0.0
  a2: 0.25
  a3: -0.25
  a4: 0.0
  a5: 1.5707963267948966
  a6: -1.5707963267948966

# Proximity-sensor volume in the head frame: "ball centre inside this box" = the sensor sees the
# ball (catch detection: > 0.25 s continuously, paper Sec. 5). Matches the pocket of robot.urdf:
# the 250 x 160 mm floor outline, from 5 mm in front of the mouth (y = -0.005) to the floor's
# inner face (y = 0.06). Assumption (the paper gives no sensor geometry).
pocket_sensor_volume:
  min: [-0.125, -0.005, -0.08]
  max: [0.125, 0.06, 0.08]

# The compliant-mesh pocket (backend.net.model=mesh, sim/net.py). Its opening and tie line (the
# frame's inner faces and lower edge, y = 0.040) come from the frame link's boxes in robot.urdf;
# its material from the backend config (conf/backend/sim.yaml, net.*).
pocket_mesh:
  frame_link: lacrosse_frame
  # Rest depth of the mesh's lowest point below the mouth plane (head y), m. parameters.md: a
  # legal pocket is roughly 60-70 mm deep (a ball in it must not sit below the sidewall's lower
  # edge). A resting ball's centre then lies at ~0.033 m, inside the sensor volume above.
  depth_m: 0.065

# Detection volume of the modelled proximity sensor in the head (sim.sensors, and what a real
# catch sensor is set up to see), head frame: "ball centre inside this box" = the sensor sees a
# ball. Its own volume, not pocket_sensor_volume (the ground-truth flag): the inner part of the
# pocket, 90 mm either side of the centre along the shaft (the frame narrows toward scoop and
# throat), from the mouth plane (y = 0) to 100 mm behind it (room for the mesh to deflect), and
# 60 mm either side across. Assumption (the paper only says the sensor is "close to the net").
proximity_sensor_volume:
  min: [-0.09, 0.0, -0.06]
  max: [0.09, 0.10, 0.06]

# Coarse catch workspace (harness.robot.Workspace), used to flag unreachable throws.
workspace:
  # reach_max_m = (upper arm 0.270) + |A3 -> wrist centre| sqrt(0.070^2 + 0.302^2) = 0.310
  #             + (wrist centre -> head origin 0.072 + 0.200) = 0.852 m fully stretched,
  #             minus this margin (assumption): keeps the arm off the stretched-elbow
  #             singularity and leaves the wrist free to orient the pocket.
  reach_margin_m: 0.12
  reach_min_m: 0.30   # assumption: closer to the shoulder the head folds onto the arm
  x_min_m: -0.20      # assumption: do not catch far behind the rail (world x)
  z_min_m: 0.30       # assumption: head origin at least 0.3 m above the floor
