<?xml version="1.0"?>
<!--
  biped5: planar 5-link biped of Mousavi-style NMPC papers (Table I of the paper).

  Conventions (SPEC section 1):
  - ROS: z up, x forward; the robot moves in the x-z plane (the paper's y is z here).
  - Every joint turns about +y: a positive rotation leans the link's upper end forward (+x),
    so a link's absolute angle theta_i (from the upward vertical) is the sum of the joint
    angles from the root: q1 = theta1, qi = theta_i - theta_(i-1).
  - Serial chain rooted at the stance ankle, the world fixed there:
    stance_ankle -> stance_shank -> stance_knee -> stance_thigh -> stance_hip -> torso
    -> swing_hip -> swing_thigh -> swing_knee -> swing_shank; frames hip and swing_ankle.
  - Link frames sit at the link's joint with its parent; stance links point up (+z), swing
    links point down (-z). CoM offsets d_i are measured from each link's lower joint.
  - Inertia about the link CoM: iyy = I_i of Table I (the only one planar motion sees).
  - Feet are massless flat soles, F_L = 0.15 m, heel at the ankle, toe ahead (+x).
-->
<robot name="biped5">
  <material name="leg_a"><color rgba="0.85 0.33 0.10 1"/></material>
  <material name="leg_b"><color rgba="0.00 0.45 0.74 1"/></material>
  <material name="body"><color rgba="0.60 0.60 0.60 1"/></material>

  <link name="stance_foot">
    <visual>
      <origin xyz="0.075 0 -0.01" rpy="0 0 0"/>
      <geometry><box size="0.15 0.06 0.02"/></geometry>
      <material name="leg_a"/>
    </visual>
  </link>

  <joint name="stance_ankle" type="revolute">
    <parent link="stance_foot"/>
    <child link="stance_shank"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="270" velocity="20"/>
  </joint>
  <link name="stance_shank">
    <inertial>
      <origin xyz="0 0 0.258" rpy="0 0 0"/>
      <mass value="5.93"/>
      <inertia ixx="0.69" ixy="0" ixz="0" iyy="0.69" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.205" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.41"/></geometry>
      <material name="leg_a"/>
    </visual>
  </link>

  <joint name="stance_knee" type="revolute">
    <parent link="stance_shank"/>
    <child link="stance_thigh"/>
    <origin xyz="0 0 0.41" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="270" velocity="20"/>
  </joint>
  <link name="stance_thigh">
    <inertial>
      <origin xyz="0 0 0.258" rpy="0 0 0"/>
      <mass value="10.9"/>
      <inertia ixx="1.31" ixy="0" ixz="0" iyy="1.31" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.205" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.41"/></geometry>
      <material name="leg_a"/>
    </visual>
  </link>

  <joint name="stance_hip" type="revolute">
    <parent link="stance_thigh"/>
    <child link="torso"/>
    <origin xyz="0 0 0.41" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="270" velocity="20"/>
  </joint>
  <link name="torso">
    <inertial>
      <origin xyz="0 0 0.391" rpy="0 0 0"/>
      <mass value="48"/>
      <inertia ixx="18.99" ixy="0" ixz="0" iyy="18.99" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><box size="0.12 0.20 0.50"/></geometry>
      <material name="body"/>
    </visual>
  </link>

  <joint name="hip_frame" type="fixed">
    <parent link="torso"/>
    <child link="hip"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="hip"/>

  <joint name="swing_hip" type="revolute">
    <parent link="torso"/>
    <child link="swing_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="270" velocity="20"/>
  </joint>
  <link name="swing_thigh">
    <inertial>
      <origin xyz="0 0 -0.152" rpy="0 0 0"/>
      <mass value="10.9"/>
      <inertia ixx="1.31" ixy="0" ixz="0" iyy="1.31" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.205" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.41"/></geometry>
      <material name="leg_b"/>
    </visual>
  </link>

  <joint name="swing_knee" type="revolute">
    <parent link="swing_thigh"/>
    <child link="swing_shank"/>
    <origin xyz="0 0 -0.41" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="270" velocity="20"/>
  </joint>
  <link name="swing_shank">
    <inertial>
      <origin xyz="0 0 -0.152" rpy="0 0 0"/>
      <mass value="5.93"/>
      <inertia ixx="0.69" ixy="0" ixz="0" iyy="0.69" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.205" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.41"/></geometry>
      <material name="leg_b"/>
    </visual>
  </link>

  <joint name="swing_ankle_frame" type="fixed">
    <parent link="swing_shank"/>
    <child link="swing_ankle"/>
    <origin xyz="0 0 -0.41" rpy="0 0 0"/>
  </joint>
  <link name="swing_ankle">
    <visual>
      <origin xyz="0.075 0 -0.01" rpy="0 0 0"/>
      <geometry><box size="0.15 0.06 0.02"/></geometry>
      <material name="leg_b"/>
    </visual>
  </link>
</robot>
