<?xml version="1.0"?>
<!-- ftlog's test rig after issue #13's real recordings: ROS-Industrial's ABB IRB 120 (its
     own xacro macro, included through $(find), with its package:// collision meshes), a
     six-axis force/torque sensor on tool0 and a 150 mm probe of 12 mm radius on the sensor.
     The sensor and the probe are ftlog's (MIT); the robot is abb_experimental's. -->
<robot name="irb120_probe" xmlns:xacro="http://ros.org/wiki/xacro">
  <xacro:arg name="probe_mass" default="0.35"/>
  <xacro:include filename="$(find abb_irb120_support)/urdf/irb120_3_58_macro.xacro"/>
  <xacro:abb_irb120_3_58 prefix=""/>
  <link name="ft_sensor"/>
  <joint name="tool0-ft_sensor" type="fixed">
    <parent link="tool0"/>
    <child link="ft_sensor"/>
    <origin xyz="0 0 0.01" rpy="0 0 0"/>
  </joint>
  <xacro:property name="m" value="$(arg probe_mass)"/>
  <link name="probe">
    <inertial>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <mass value="${m}"/>
      <inertia ixx="${m * (3 * 0.012**2 + 0.15**2) / 12}" ixy="0" ixz="0"
               iyy="${m * (3 * 0.012**2 + 0.15**2) / 12}" iyz="0" izz="${m * 0.012**2 / 2}"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.012" length="0.15"/>
      </geometry>
    </collision>
  </link>
  <joint name="probe_joint" type="fixed">
    <parent link="ft_sensor"/>
    <child link="probe"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
  </joint>
</robot>
