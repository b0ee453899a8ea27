<?xml version="1.0"?>
<!--
  Franka Emika Panda, kinematics only (no meshes, no collision geometry, no inertias).

  Written for rocksight from the manufacturer's published parameters (Franka
  Control Interface documentation, "Robot and interface specifications"):
  modified (Craig) Denavit-Hartenberg, joint i:
      a_{i-1}     = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]            m
      d_i         = [0.333, 0, 0.316, 0, 0.384, 0, 0]                m
      alpha_{i-1} = [0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2]        rad
      flange: d = 0.107 m along z7.
  A joint origin is Rot_x(alpha) Trans_x(a) Trans_z(d): xyz = (a, -d sin(alpha), d cos(alpha)),
  rpy = (alpha, 0, 0); the joint turns about its local z.
  Joint position limits (rad), velocity limits (rad/s) and torque limits (N m)
  from the same datasheet:
      q1 q3 q5 q7: [-2.8973, 2.8973]   q2: [-1.7628, 1.7628]
      q4: [-3.0718, -0.0698]            q6: [-0.0175, 3.7525]
      dq: 2.1750 (joints 1-4), 2.6100 (joints 5-7)
      tau: 87 (joints 1-4), 12 (joints 5-7)
  The end-effector frame is panda_link8, the flange (ISO 9409-1-A50): z out of
  the flange. The sampler's tool offset is added in rocksight's config, not here.
-->
<robot name="panda">
  <link name="panda_link0"/>
  <link name="panda_link1"/>
  <link name="panda_link2"/>
  <link name="panda_link3"/>
  <link name="panda_link4"/>
  <link name="panda_link5"/>
  <link name="panda_link6"/>
  <link name="panda_link7"/>
  <link name="panda_link8"/>

  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.1750" effort="87"/>
  </joint>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.1750" effort="87"/>
  </joint>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.1750" effort="87"/>
  </joint>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.1750" effort="87"/>
  </joint>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.6100" effort="12"/>
  </joint>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.6100" effort="12"/>
  </joint>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.6100" effort="12"/>
  </joint>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
</robot>
