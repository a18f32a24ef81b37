<?xml version="1.0"?>
<robot name="ur5e" xmlns:drake="http://drake.mit.edu">
  <!-- Universal Robots UR5e arm, standard DH parameters published by Universal Robots
       ("DH parameters for calculations of kinematics and dynamics"):
       a = (0, -0.425, -0.3922, 0, 0, 0) m, d = (0.1625, 0, 0, 0.1333, 0.0997, 0.0996) m,
       alpha = (pi/2, 0, 0, pi/2, -pi/2, 0).  Frame conventions as puma560.urdf: body
       frame of linkI = standard DH frame I-1, rotated by q_I about its z axis and moved
       d_I along it; joint I's origin is Tx(a_{I-1}) Rx(alpha_{I-1}) Tz(d_I).  Standard DH
       frame I = (body frame of linkI) * Tx(a_I) * Rx(alpha_I); for link6 (a6 = alpha6 = 0)
       the body frame IS DH frame 6, the tool flange.  Masses and centres of mass are UR's
       published values (DH link frames), inertia tensors those of UR's ROS 2 description
       (about the centre of mass, DH link frame): the inertial origin is the centre of mass
       and its rpy = (alpha_I, 0, 0) turns the body frame into the DH frame.  Limits: joint
       speeds 180 deg/s and torques 150/150/150/28/28/28 N m (datasheet), ranges +-360 deg,
       elbow +-180 deg.  Gear ratio 101 and rotor inertias are estimates (UR publishes none);
       no joint damping.  Visual geometry: plain cylinders, no collision geometry.
       models/README.md documents every number. -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0044" ixy="0" ixz="0" iyy="0.0044" iyz="0" izz="0.0072"/>
    </inertial>
    <visual name="base">
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.09"/></geometry>
      <material name="base_mat"><color rgba="0.30 0.30 0.32 1"/></material>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0 -0.00193 -0.02561" rpy="1.5707963267948966 0 0"/>
      <mass value="3.761"/>
      <inertia ixx="0.0070021" ixy="7.3e-07" ixz="-1.053e-05" iyy="0.00648091" iyz="0.00049994" izz="0.00657286"/>
    </inertial>
    <visual name="shoulder_column">
      <origin xyz="0 0 -0.0125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="shoulder_column_mat"><color rgba="0.62 0.63 0.65 1"/></material>
    </visual>
    <visual name="shoulder_cap">
      <origin xyz="0 0.06 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.062" length="0.02"/></geometry>
      <material name="shoulder_cap_mat"><color rgba="0.55 0.60 0.66 1"/></material>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="-0.2125 0 0.11336" rpy="0 0 0"/>
      <mass value="8.058"/>
      <inertia ixx="0.01505885" ixy="-5.4e-05" ixz="5.63e-06" iyy="0.33388086" iyz="-1.81e-06" izz="0.33247207"/>
    </inertial>
    <visual name="shoulder_knuckle">
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.15"/></geometry>
      <material name="shoulder_knuckle_mat"><color rgba="0.62 0.63 0.65 1"/></material>
    </visual>
    <visual name="upper_arm">
      <origin xyz="-0.2125 0 0.138" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.425"/></geometry>
      <material name="upper_arm_mat"><color rgba="0.62 0.63 0.65 1"/></material>
    </visual>
    <visual name="elbow_knuckle">
      <origin xyz="-0.425 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
      <material name="elbow_knuckle_mat"><color rgba="0.62 0.63 0.65 1"/></material>
    </visual>
    <visual name="elbow_cap">
      <origin xyz="-0.425 0 0.155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.052" length="0.01"/></geometry>
      <material name="elbow_cap_mat"><color rgba="0.55 0.60 0.66 1"/></material>
    </visual>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="-0.2422 0 0.0265" rpy="0 0 0"/>
      <mass value="2.846"/>
      <inertia ixx="0.00399632" ixy="-1.365e-05" ixz="0.00137272" iyy="0.07879254" iyz="-6.6e-06" izz="0.0784851"/>
    </inertial>
    <visual name="forearm">
      <origin xyz="-0.1961 0 0.02" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.038" length="0.3922"/></geometry>
      <material name="forearm_mat"><color rgba="0.62 0.63 0.65 1"/></material>
    </visual>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0 -0.01634 -0.0018" rpy="1.5707963267948966 0 0"/>
      <mass value="1.37"/>
      <inertia ixx="0.00165491" ixy="-2.82e-06" ixz="-4.38e-06" iyy="0.00135962" iyz="0.00010157" izz="0.00126279"/>
    </inertial>
    <visual name="wrist1_housing">
      <origin xyz="0 0 -0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.15"/></geometry>
      <material name="wrist1_housing_mat"><color rgba="0.62 0.63 0.65 1"/></material>
    </visual>
    <visual name="wrist1_cap">
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.039" length="0.01"/></geometry>
      <material name="wrist1_cap_mat"><color rgba="0.55 0.60 0.66 1"/></material>
    </visual>
  </link>
  <link name="link5">
    <inertial>
      <origin xyz="0 0.01634 -0.0018" rpy="-1.5707963267948966 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.00135617" ixy="-2.74e-06" ixz="4.44e-06" iyy="0.00127827" iyz="-5.048e-05" izz="0.00096614"/>
    </inertial>
    <visual name="wrist2_housing">
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.1"/></geometry>
      <material name="wrist2_housing_mat"><color rgba="0.62 0.63 0.65 1"/></material>
    </visual>
    <visual name="wrist2_cap">
      <origin xyz="0 0 -0.065" rpy="0 0 0"/>
      <geometry><cylinder radius="0.039" length="0.01"/></geometry>
      <material name="wrist2_cap_mat"><color rgba="0.55 0.60 0.66 1"/></material>
    </visual>
  </link>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 -0.001159" rpy="0 0 0"/>
      <mass value="0.365"/>
      <inertia ixx="0.00018694" ixy="6e-08" ixz="-1.7e-07" iyy="0.00018908" iyz="-9.2e-07" izz="0.00025756"/>
    </inertial>
    <visual name="wrist3_housing">
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.09"/></geometry>
      <material name="wrist3_housing_mat"><color rgba="0.62 0.63 0.65 1"/></material>
    </visual>
    <visual name="flange">
      <origin xyz="0 0 -0.003" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.006"/></geometry>
      <material name="flange_mat"><color rgba="0.30 0.30 0.32 1"/></material>
    </visual>
    <visual name="tool_adapter">
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.045"/></geometry>
      <material name="tool_adapter_mat"><color rgba="0.30 0.30 0.32 1"/></material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1625" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="-0.3922 0 0.1333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 -0.0997 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0.0996 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <transmission name="joint1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint1_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="0.0001"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
  <transmission name="joint2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint2">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint2_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="0.0001"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
  <transmission name="joint3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint3">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint3_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="0.0001"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
  <transmission name="joint4_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint4">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint4_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="1e-05"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
  <transmission name="joint5_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint5">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint5_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="1e-05"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
  <transmission name="joint6_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint6">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint6_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="1e-05"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
</robot>
