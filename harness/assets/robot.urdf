<?xml version="1.0"?>
<!--
  ABB IRB 120T on a 1-D linear rail (7 DOF) with a lacrosse head: the project's only robot
  description. PyBullet loads this file; harness.robot parses the same joint origins, axes and
  limits for FK / Jacobians / CasADi, so there is nothing to keep in sync by hand.

  Sources (see /work/shared/reference/parameters.md):
    * Arm joint origins and axes: ABB's published IRB 120 kinematics (as in the ROS-Industrial
      URDF, Apache-2.0). Position limits and max speeds: the IRB 120T data sheet table.
    * Link masses: ABB CAD masses (A1..A6 links: 3.067, 3.909, 2.944, 1.328, 0.546, 0.137 kg).
      Geometry: primitive boxes/cylinders of roughly the link envelope; the inertia tensors are
      those of the listed primitive with the CAD mass (uniform density), about the link COM.
    * Rail: ASSUMPTION (Festo toothed-belt axis class): +-0.9 m stroke, 2.5 m/s, 600 N.
    * Effort limits: ASSUMPTION (ABB publishes none): plausible output torques incl. gearbox.
    * Carriage: ASSUMPTION, 0.3 x 0.3 x 0.05 m, 5 kg (the IRB base's 6.215 kg is not added:
      the sim drives joints kinematically, so link masses only matter to a torque-driven sim).
    * Lacrosse head: ASSUMPTION from men's head dimensions: 250 x 160 mm floor, 60 mm deep
      pocket, 12 mm thick walls, 0.35 kg spread uniformly over the boxes (density 272 kg/m^3).
      Two collision sets, one per pocket model (backend.net.model, sim/net.py): link `head`
      holds the rigid bucket (floor + 72 mm walls, model `rigid`); link `lacrosse_frame` the
      frame alone (scoop, sidewalls, throat, shaft stub) around the compliant mesh (model `mesh`).

  Frames: world z up; the rail runs along world y; the robot faces +x at q = 0.
  At q = 0 the upper arm is vertical and the forearm/flange point along +x.
  Head frame `head` = flange orientation translated 0.20 m along flange x, origin at the centre
  of the pocket's mouth: head x along the shaft, head y = catching-plane normal (the paper's e2)
  pointing INTO the pocket (along the ball's velocity as it enters), head z = x cross y.
  Pocket (head frame): floor inner face at y = +0.06, rim (mouth) at y = 0.

  PyBullet (fixed base, no URDF_MERGE_FIXED_LINKS): joint/link index == order below:
    0 rail/carriage, 1 a1/link1, ..., 6 a6/link6, 7 head (fixed), 8 lacrosse_frame (fixed,
    child of head, off the kinematic chain). Base = pedestal (index -1).
-->
<robot name="irb120t_rail_lacrosse">

  <material name="grey"><color rgba="0.55 0.55 0.55 1"/></material>
  <material name="orange"><color rgba="0.95 0.45 0.10 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="net"><color rgba="0.90 0.90 0.95 1"/></material>

  <!-- Rail support, fixed at the world origin; rail top at z = 0.70 m. -->
  <link name="pedestal">
    <inertial>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <mass value="60.0"/>
      <inertia ixx="26.65" ixy="0" ixz="0" iyy="2.9" iyz="0" izz="24.65"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <geometry><box size="0.30 2.20 0.70"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <geometry><box size="0.30 2.20 0.70"/></geometry>
    </collision>
  </link>

  <!-- q[0]: rail, prismatic along world y. -->
  <joint name="rail" type="prismatic">
    <parent link="pedestal"/>
    <child link="carriage"/>
    <origin xyz="0 0 0.70" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" velocity="2.5" effort="600"/>
  </joint>

  <link name="carriage">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.038542" ixy="0" ixz="0" iyy="0.038542" iyz="0" izz="0.075"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.30 0.30 0.05"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.30 0.30 0.05"/></geometry>
    </collision>
  </link>

  <!-- q[1]: A1, about z, on the carriage top (arm base at z = 0.75 m). -->
  <joint name="a1" type="revolute">
    <parent link="carriage"/>
    <child link="link1"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.880" upper="2.880" velocity="4.363" effort="60"/>
  </joint>

  <!-- link1: A1 -> A2 column, cylinder r 0.07, 0.29 long, 3.067 kg. -->
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.145" rpy="0 0 0"/>
      <mass value="3.067"/>
      <inertia ixx="0.025252" ixy="0" ixz="0" iyy="0.025252" iyz="0" izz="0.007514"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.145" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.29"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.145" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.29"/></geometry>
    </collision>
  </link>

  <!-- q[2]: A2 (shoulder), about y, 0.290 m above A1's origin. -->
  <joint name="a2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.290" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.920" upper="1.920" velocity="4.363" effort="60"/>
  </joint>

  <!-- link2: upper arm, box 0.06 x 0.12 x 0.27, 3.909 kg. -->
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <mass value="3.909"/>
      <inertia ixx="0.028438" ixy="0" ixz="0" iyy="0.02492" iyz="0" izz="0.005863"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><box size="0.06 0.12 0.27"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><box size="0.06 0.12 0.27"/></geometry>
    </collision>
  </link>

  <!-- q[3]: A3 (elbow), about y, 0.270 m above A2. -->
  <joint name="a3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.270" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.920" upper="1.222" velocity="4.363" effort="40"/>
  </joint>

  <!-- link3: elbow housing, box 0.12 x 0.10 x 0.10, 2.944 kg. -->
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="2.944"/>
      <inertia ixx="0.004907" ixy="0" ixz="0" iyy="0.005986" iyz="0" izz="0.005986"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.12 0.10 0.10"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.12 0.10 0.10"/></geometry>
    </collision>
  </link>

  <!-- q[4]: A4 (forearm roll), about x, 0.070 m above A3. -->
  <joint name="a4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.070" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.793" upper="2.793" velocity="7.330" effort="15"/>
  </joint>

  <!-- link4: forearm, cylinder along x, r 0.035, 0.27 long, 1.328 kg. -->
  <link name="link4">
    <inertial>
      <origin xyz="0.135 0 0" rpy="0 0 0"/>
      <mass value="1.328"/>
      <inertia ixx="0.000813" ixy="0" ixz="0" iyy="0.008474" iyz="0" izz="0.008474"/>
    </inertial>
    <visual>
      <origin xyz="0.135 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.27"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0.135 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.27"/></geometry>
    </collision>
  </link>

  <!-- q[5]: A5 (wrist bend), about y, 0.302 m along x from A4. -->
  <joint name="a5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.302 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="2.094" velocity="10.297" effort="15"/>
  </joint>

  <!-- link5: wrist, cylinder along y (the A5 axis), r 0.035, 0.07 long, 0.546 kg. -->
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.546"/>
      <inertia ixx="0.00039" ixy="0" ixz="0" iyy="0.000334" iyz="0" izz="0.00039"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
    </collision>
  </link>

  <!-- q[6]: A6 (flange roll), about x, 0.072 m along x from A5; link6 frame = tool flange. -->
  <joint name="a6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0.072 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.981" upper="6.981" velocity="10.472" effort="10"/>
  </joint>

  <!-- link6: flange disc just behind the flange face, r 0.02, 12 mm, 0.137 kg. -->
  <link name="link6">
    <inertial>
      <origin xyz="-0.006 0 0" rpy="0 0 0"/>
      <mass value="0.137"/>
      <inertia ixx="2.74e-05" ixy="0" ixz="0" iyy="1.5344e-05" iyz="0" izz="1.5344e-05"/>
    </inertial>
    <visual>
      <origin xyz="-0.006 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.012"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="-0.006 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.012"/></geometry>
    </collision>
  </link>

  <!-- Lacrosse head: 0.20 m beyond the flange along flange x, same orientation as the flange. -->
  <joint name="head_mount" type="fixed">
    <parent link="link6"/>
    <child link="head"/>
    <origin xyz="0.20 0 0" rpy="0 0 0"/>
  </joint>

  <!--
    head link (all coordinates in the head frame; mouth centre at the origin):
      floor    x [-0.125, 0.125]  y [0.060, 0.072]  z [-0.080, 0.080]   inner face y = 0.06
      wall_xp  x [ 0.125, 0.137]  y [0.000, 0.072]  z [-0.092, 0.092]   (scoop end)
      wall_xn  x [-0.137,-0.125]  y [0.000, 0.072]  z [-0.092, 0.092]   (throat end)
      wall_zp  x [-0.125, 0.125]  y [0.000, 0.072]  z [ 0.080, 0.092]
      wall_zn  x [-0.125, 0.125]  y [0.000, 0.072]  z [-0.092,-0.080]
      throat   x [-0.200,-0.137]  y [-0.015,0.015]  z [-0.015, 0.015]   (flange -> pocket)
    Mass 0.35 kg split by volume; COM and inertia tensor of the composite about its COM
    (parallel-axis theorem).
  -->
  <link name="head">
    <inertial>
      <origin xyz="-0.007425 0.045605 0" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="1.5903e-03" ixy="-1.1852e-04" ixz="0" iyy="4.5954e-03" iyz="0" izz="3.3972e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0.066 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.012 0.16"/></geometry>
      <material name="net"/>
    </visual>
    <visual>
      <origin xyz="0.131 0.036 0" rpy="0 0 0"/>
      <geometry><box size="0.012 0.072 0.184"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="-0.131 0.036 0" rpy="0 0 0"/>
      <geometry><box size="0.012 0.072 0.184"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0 0.036 0.086" rpy="0 0 0"/>
      <geometry><box size="0.25 0.072 0.012"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0 0.036 -0.086" rpy="0 0 0"/>
      <geometry><box size="0.25 0.072 0.012"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="-0.1685 0 0" rpy="0 0 0"/>
      <geometry><box size="0.063 0.03 0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0.066 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.012 0.16"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.131 0.036 0" rpy="0 0 0"/>
      <geometry><box size="0.012 0.072 0.184"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.131 0.036 0" rpy="0 0 0"/>
      <geometry><box size="0.012 0.072 0.184"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.036 0.086" rpy="0 0 0"/>
      <geometry><box size="0.25 0.072 0.012"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.036 -0.086" rpy="0 0 0"/>
      <geometry><box size="0.25 0.072 0.012"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.1685 0 0" rpy="0 0 0"/>
      <geometry><box size="0.063 0.03 0.03"/></geometry>
    </collision>
  </link>

  <!--
    The lacrosse head's rigid frame, for the compliant-mesh pocket (backend.net.model=mesh,
    sim/net.py): the moulded frame only, no floor: the pocket is a mesh whose forces sim/net.py
    computes, tied along the frame's lower edge (y = 0.040) and hanging to robot.yaml's
    pocket_mesh.depth_m. Head frame coordinates, 12 mm boxes (PyBullet needs >= 10 mm):
      scoop           x [ 0.125, 0.137]  y [0, 0.040]  z [-0.092, 0.092]
      throat          x [-0.137,-0.125]  y [0, 0.040]  z [-0.092, 0.092]   (ball stop)
      sidewall_left   x [-0.125, 0.125]  y [0, 0.040]  z [ 0.080, 0.092]   (head +z)
      sidewall_right  x [-0.125, 0.125]  y [0, 0.040]  z [-0.092,-0.080]
      shaft           x [-0.200,-0.137]  y [-0.015, 0.015]  z [-0.015, 0.015]
    Sidewalls 40 mm tall: ASSUMPTION within the men's rule (<= 2 in = 51 mm, parameters.md);
    the 250 x 160 mm opening is the head link's (one inside width, no taper to the 76 mm throat).
    Every box lies inside the head link's bucket walls, so in the rigid model (this link's
    collisions off for the ball) nothing changes; in the mesh model the head link's collisions
    are off for the ball instead. Massless (the head's 0.35 kg stays on the head link, so the
    arm's dynamics are the same in both models); inertial origin = link frame, so PyBullet's
    link velocity is the head frame origin's.
  -->
  <joint name="frame_mount" type="fixed">
    <parent link="head"/>
    <child link="lacrosse_frame"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="lacrosse_frame">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <collision name="scoop">
      <origin xyz="0.131 0.020 0" rpy="0 0 0"/>
      <geometry><box size="0.012 0.040 0.184"/></geometry>
    </collision>
    <collision name="throat">
      <origin xyz="-0.131 0.020 0" rpy="0 0 0"/>
      <geometry><box size="0.012 0.040 0.184"/></geometry>
    </collision>
    <collision name="sidewall_left">
      <origin xyz="0 0.020 0.086" rpy="0 0 0"/>
      <geometry><box size="0.25 0.040 0.012"/></geometry>
    </collision>
    <collision name="sidewall_right">
      <origin xyz="0 0.020 -0.086" rpy="0 0 0"/>
      <geometry><box size="0.25 0.040 0.012"/></geometry>
    </collision>
    <collision name="shaft">
      <origin xyz="-0.1685 0 0" rpy="0 0 0"/>
      <geometry><box size="0.063 0.03 0.03"/></geometry>
    </collision>
  </link>

</robot>
