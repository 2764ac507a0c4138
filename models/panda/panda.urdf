<?xml version="1.0"?>
<!--
  Franka Emika Panda arm with the Franka hand, for Drake.

  Kinematics (joint origins, axes, position / velocity / effort limits) follow
  Franka's published parameters (modified Denavit-Hartenberg table of the
  Franka Control Interface documentation):
      a     = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]  m
      d     = [0.333, 0, 0.316, 0, 0.384, 0, 0]     m, flange d = 0.107 m
      alpha = [0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2]
  Link masses and centres of mass follow the identified values of Gaz et al.,
  "Dynamic identification of the Franka Emika Panda robot" (RA-L 2019);
  rotational inertias are those of the solid primitives below with that mass.

  Geometry is made of primitives only (cylinders, spheres, boxes), so the model
  needs no mesh files. Visual and collision geometry coincide. The finger pads
  are compliant hydroelastic so that grasps produce contact patches.

  Frames: panda_link0 is the base (z up). panda_hand is the hand frame (z along
  the approach direction, y along finger motion). panda_tool is the tool centre
  point between the fingertip pads, 0.1034 m from the hand frame along z.
  SI units throughout.
-->
<robot xmlns:drake="http://drake.mit.edu" name="panda">
  <material name="panda_white"><color rgba="0.95 0.95 0.95 1"/></material>
  <material name="panda_grey"><color rgba="0.25 0.25 0.27 1"/></material>
  <material name="panda_black"><color rgba="0.08 0.08 0.08 1"/></material>

  <!-- ============================ base ============================ -->
  <link name="panda_link0">
    <inertial>
      <origin xyz="-0.025 0 0.06" rpy="0 0 0"/>
      <mass value="2.8"/>
      <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.015" iyz="0" izz="0.010"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual>
      <origin xyz="-0.085 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.11 0.12 0.09"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.142" rpy="0 0 0"/>
      <geometry><cylinder radius="0.062" length="0.006"/></geometry>
      <material name="panda_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.085 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.11 0.12 0.09"/></geometry>
    </collision>
  </link>

  <!-- ============================ link 1 ============================ -->
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.1750" effort="87"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="panda_link1">
    <inertial>
      <origin xyz="0.003875 0.002081 -0.1" rpy="0 0 0"/>
      <mass value="4.970684"/>
      <inertia ixx="0.021" ixy="0" ixz="0" iyy="0.021" iyz="0" izz="0.009"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>

  <!-- ============================ link 2 ============================ -->
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.1750" effort="87"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="panda_link2">
    <inertial>
      <origin xyz="-0.003141 -0.02872 0.003495" rpy="0 0 0"/>
      <mass value="0.646926"/>
      <inertia ixx="0.0027" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0027"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.062" length="0.125"/></geometry>
      <material name="panda_grey"/>
    </visual>
    <visual>
      <origin xyz="0 -0.12 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.16"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.062" length="0.125"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.12 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.16"/></geometry>
    </collision>
  </link>

  <!-- ============================ link 3 ============================ -->
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.1750" effort="87"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="panda_link3">
    <inertial>
      <origin xyz="0.027518 0.039252 -0.066502" rpy="0 0 0"/>
      <mass value="3.228604"/>
      <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.006"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.15"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual>
      <origin xyz="0.04 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.1 0.1"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual>
      <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.056" length="0.12"/></geometry>
      <material name="panda_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.15"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.056" length="0.12"/></geometry>
    </collision>
  </link>

  <!-- ============================ link 4 ============================ -->
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.1750" effort="87"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="panda_link4">
    <inertial>
      <origin xyz="-0.05317 0.104419 0.027454" rpy="0 0 0"/>
      <mass value="3.587895"/>
      <inertia ixx="0.013" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.013"/>
    </inertial>
    <visual>
      <origin xyz="-0.04 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.1 0.1"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual>
      <origin xyz="-0.0825 0.07 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.14"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision>
      <origin xyz="-0.04 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.1 0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.0825 0.07 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.14"/></geometry>
    </collision>
  </link>

  <!-- ============================ link 5 ============================ -->
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.6100" effort="12"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="panda_link5">
    <inertial>
      <origin xyz="-0.011953 0.041065 -0.038437" rpy="0 0 0"/>
      <mass value="1.225946"/>
      <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.21"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual>
      <origin xyz="0 0.045 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.07 0.07 0.1"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.21"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.045 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.07 0.07 0.1"/></geometry>
    </collision>
  </link>

  <!-- ============================ link 6 ============================ -->
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.6100" effort="12"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="panda_link6">
    <inertial>
      <origin xyz="0.060149 -0.014117 -0.010517" rpy="0 0 0"/>
      <mass value="1.666555"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.12"/></geometry>
      <material name="panda_grey"/>
    </visual>
    <visual>
      <origin xyz="0.045 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.045 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
    </collision>
  </link>

  <!-- ============================ link 7 ============================ -->
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.6100" effort="12"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="panda_link7">
    <inertial>
      <origin xyz="0.010517 -0.004252 0.061597" rpy="0 0 0"/>
      <mass value="0.735522"/>
      <inertia ixx="0.0030" ixy="0" ixz="0" iyy="0.0030" iyz="0" izz="0.0015"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.104" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.006"/></geometry>
      <material name="panda_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
    </collision>
  </link>

  <!-- ============================ hand ============================ -->
  <!-- The flange (d = 0.107 m) carries the hand, turned by -pi/4 about z. -->
  <joint name="panda_hand_joint" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_hand"/>
    <origin xyz="0 0 0.107" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <link name="panda_hand">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.73"/>
      <inertia ixx="0.0027" ixy="0" ixz="0" iyy="0.00042" iyz="0" izz="0.0026"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.015"/></geometry>
      <material name="panda_black"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.0365" rpy="0 0 0"/>
      <geometry><box size="0.055 0.2 0.043"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.0555" rpy="0 0 0"/>
      <geometry><box size="0.035 0.12 0.006"/></geometry>
      <material name="panda_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0315" rpy="0 0 0"/>
      <geometry><box size="0.055 0.2 0.053"/></geometry>
    </collision>
  </link>
  <frame name="panda_tool" link="panda_hand" xyz="0 0 0.1034" rpy="0 0 0"/>

  <!-- Fingers: prismatic, 0 (closed, pads touching) to 0.04 m (open) each.
       The finger frame's origin lies on the pad's inner face. -->
  <joint name="panda_finger_joint1" type="prismatic">
    <parent link="panda_hand"/>
    <child link="panda_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" velocity="0.2" effort="70"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="panda_leftfinger">
    <inertial>
      <origin xyz="0 0.006 0.027" rpy="0 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="4.0e-6" ixy="0" ixz="0" iyy="4.1e-6" iyz="0" izz="7.0e-7"/>
    </inertial>
    <visual>
      <origin xyz="0 0.006 0.027" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.054"/></geometry>
      <material name="panda_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.006 0.027" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.054"/></geometry>
      <drake:proximity_properties>
        <drake:compliant_hydroelastic/>
        <drake:hydroelastic_modulus value="5.0e6"/>
        <drake:hunt_crossley_dissipation value="5.0"/>
        <drake:mu_dynamic value="1.0"/>
        <drake:mu_static value="1.0"/>
      </drake:proximity_properties>
    </collision>
  </link>
  <joint name="panda_finger_joint2" type="prismatic">
    <parent link="panda_hand"/>
    <child link="panda_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" velocity="0.2" effort="70"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="panda_rightfinger">
    <inertial>
      <origin xyz="0 -0.006 0.027" rpy="0 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="4.0e-6" ixy="0" ixz="0" iyy="4.1e-6" iyz="0" izz="7.0e-7"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.006 0.027" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.054"/></geometry>
      <material name="panda_grey"/>
    </visual>
    <collision>
      <origin xyz="0 -0.006 0.027" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.054"/></geometry>
      <drake:proximity_properties>
        <drake:compliant_hydroelastic/>
        <drake:hydroelastic_modulus value="5.0e6"/>
        <drake:hunt_crossley_dissipation value="5.0"/>
        <drake:mu_dynamic value="1.0"/>
        <drake:mu_static value="1.0"/>
      </drake:proximity_properties>
    </collision>
  </link>

  <!-- Actuators: one per joint. The station gives them PD gains (joint
       impedance for the arm, position control for the fingers). -->
  <transmission name="panda_tr1"><type>SimpleTransmission</type>
    <joint name="panda_joint1"/><actuator name="panda_motor1"/></transmission>
  <transmission name="panda_tr2"><type>SimpleTransmission</type>
    <joint name="panda_joint2"/><actuator name="panda_motor2"/></transmission>
  <transmission name="panda_tr3"><type>SimpleTransmission</type>
    <joint name="panda_joint3"/><actuator name="panda_motor3"/></transmission>
  <transmission name="panda_tr4"><type>SimpleTransmission</type>
    <joint name="panda_joint4"/><actuator name="panda_motor4"/></transmission>
  <transmission name="panda_tr5"><type>SimpleTransmission</type>
    <joint name="panda_joint5"/><actuator name="panda_motor5"/></transmission>
  <transmission name="panda_tr6"><type>SimpleTransmission</type>
    <joint name="panda_joint6"/><actuator name="panda_motor6"/></transmission>
  <transmission name="panda_tr7"><type>SimpleTransmission</type>
    <joint name="panda_joint7"/><actuator name="panda_motor7"/></transmission>
  <transmission name="panda_tr_finger1"><type>SimpleTransmission</type>
    <joint name="panda_finger_joint1"/><actuator name="panda_finger_motor1"/></transmission>
  <transmission name="panda_tr_finger2"><type>SimpleTransmission</type>
    <joint name="panda_finger_joint2"/><actuator name="panda_finger_motor2"/></transmission>

  <!-- Collision filters beyond adjacent links (Drake filters those itself):
       links whose primitive envelopes overlap by construction. -->
  <drake:collision_filter_group name="shoulder">
    <drake:member link="panda_link0"/>
    <drake:member link="panda_link1"/>
    <drake:member link="panda_link2"/>
    <drake:ignored_collision_filter_group name="shoulder"/>
  </drake:collision_filter_group>
  <drake:collision_filter_group name="elbow">
    <drake:member link="panda_link2"/>
    <drake:member link="panda_link3"/>
    <drake:member link="panda_link4"/>
    <drake:member link="panda_link5"/>
    <drake:ignored_collision_filter_group name="elbow"/>
  </drake:collision_filter_group>
  <drake:collision_filter_group name="wrist">
    <drake:member link="panda_link5"/>
    <drake:member link="panda_link6"/>
    <drake:member link="panda_link7"/>
    <drake:member link="panda_hand"/>
    <drake:ignored_collision_filter_group name="wrist"/>
  </drake:collision_filter_group>
  <drake:collision_filter_group name="hand">
    <drake:member link="panda_link7"/>
    <drake:member link="panda_hand"/>
    <drake:member link="panda_leftfinger"/>
    <drake:member link="panda_rightfinger"/>
    <drake:ignored_collision_filter_group name="hand"/>
  </drake:collision_filter_group>
</robot>
