<?xml version="1.0"?>
<!-- Six-DOF anthropomorphic arm of the WMSDM (wheeled mobile six-DOF manipulator).
     Joint table: docs/model.md ("The six-DOF arm"); base_link is the mounting point C on the
     platform, on the ground plane (z = 0). Lengths in m, angles in rad.
     h = 0.698, l1 = 0.065, l2 = 0.555, l3 = 0.19, l4 = 0.13, l5 = 0.082, l6 = 0.018.
     Joint position/velocity limits are not given by the paper (docs/model.md): the values below
     are a documented choice (position +-pi, velocity 2 rad/s) used only by constrained
     formulations that ask for the URDF limits. -->
<robot name="wmsdm_arm">
  <link name="base_link"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="link3"/>
  <link name="link4"/>
  <link name="link5"/>
  <link name="link6"/>
  <link name="ee_link"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.698" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="2.0" effort="100"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.065" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="2.0" effort="100"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 0.555 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="2.0" effort="100"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0 0.19 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="2.0" effort="100"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.13" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="2.0" effort="100"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0.082 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="2.0" effort="100"/>
  </joint>
  <joint name="ee_joint" type="fixed">
    <parent link="link6"/><child link="ee_link"/>
    <origin xyz="0 0 0.018" rpy="0 0 0"/>
  </joint>
</robot>
