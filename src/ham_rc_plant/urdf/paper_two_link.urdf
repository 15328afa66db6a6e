<?xml version="1.0"?>
<!--
  The two-link planar arm of the paper's §4 (ham_rc_plant.models.paper_two_link), as a URDF.

  Both joints turn about z and the links lie in the x-y plane: a horizontal plane, so gravity
  (along −z) exerts no joint torque. With link lengths l_i, masses m_i, centres of mass at l_ci
  along each link and moments of inertia I_i about z at the centre of mass, the inertia matrix is

      M(q) = [[b1 + b2 + 2 b3 cos θ2, b2 + b3 cos θ2], [b2 + b3 cos θ2, b2]]
      b1 = I1 + m1 lc1² + m2 l1²,   b2 = I2 + m2 lc2²,   b3 = m2 l1 lc2.

  The paper's b1 = 2.292, b2 = 0.600, b3 = 0.750 kg m² follow from

      l1 = 1.0 m, m2 = 1.5 kg, lc2 = 0.5 m:   b3 = 1.5 · 1.0 · 0.5             = 0.750
      I2 = 0.225 kg m²:                        b2 = 0.225 + 1.5 · 0.5²          = 0.600
      m1 = 2.0 kg, lc1 = 0.5 m, I1 = 0.292:    b1 = 0.292 + 2.0 · 0.5² + 1.5 · 1² = 2.292

  (l2 = 1.0 m only places the tip.) I1 and I2 exceed a uniform rod's m l²/12 (0.167, 0.125):
  each link carries its mass near both ends, as a link with a motor at each joint does. Only
  I_zz enters planar motion; I_yy = I_zz and a small I_xx make each a physical rod-like tensor
  (the triangle inequalities hold). Joint friction is the paper's d1 = 0.2415, d2 = 0.2457
  N m s/rad as <dynamics damping>.

  The limits are not the paper's (it gives none): wide enough for config/optimal.yaml, whose
  perturbed periods reach 6.2 rad, 37 rad/s and 1000 N m.
-->
<robot name="paper_two_link">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-8.0" upper="8.0" effort="1500.0" velocity="50.0"/>
    <dynamics damping="0.2415" friction="0.0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.292" iyz="0" izz="0.292"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.06 0.06"/></geometry>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-8.0" upper="8.0" effort="1500.0" velocity="50.0"/>
    <dynamics damping="0.2457" friction="0.0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.225" iyz="0" izz="0.225"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.05 0.05"/></geometry>
    </visual>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
