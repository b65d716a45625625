<?xml version="1.0"?>
<!-- A seven-DOF arm shaped like a KUKA LBR iiwa (alternating z / y axes, offsets in the
     link frames, one yawed origin), used to show that nothing in the kinematics is specific
     to the WMSDM arm. Numbers are round values, not a vendor model. Lengths in m. -->
<robot name="iiwa7_like">
  <link name="mount"/>
  <link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/>
  <link name="l5"/><link name="l6"/><link name="l7"/><link name="tool"/>
  <joint name="a1" type="revolute">
    <parent link="mount"/><child link="l1"/>
    <origin xyz="0.05 0 0.45" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" velocity="1.7" effort="300"/>
  </joint>
  <joint name="a2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.19" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" velocity="1.7" effort="300"/>
  </joint>
  <joint name="a3" type="revolute">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.21" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" velocity="1.7" effort="300"/>
  </joint>
  <joint name="a4" type="revolute">
    <parent link="l3"/><child link="l4"/>
    <origin xyz="0 0 0.19" rpy="0 0 0.7853981633974483"/><axis xyz="0 -1 0"/>
    <limit lower="-2.09" upper="2.09" velocity="2.2" effort="300"/>
  </joint>
  <joint name="a5" type="revolute">
    <parent link="l4"/><child link="l5"/>
    <origin xyz="0 0 0.21" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" velocity="2.2" effort="300"/>
  </joint>
  <joint name="a6" type="revolute">
    <parent link="l5"/><child link="l6"/>
    <origin xyz="0 0 0.19" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" velocity="3.1" effort="300"/>
  </joint>
  <joint name="a7" type="revolute">
    <parent link="l6"/><child link="l7"/>
    <origin xyz="0 0 0.081" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" velocity="3.1" effort="300"/>
  </joint>
  <joint name="flange" type="fixed">
    <parent link="l7"/><child link="tool"/>
    <origin xyz="0 0.02 0.126" rpy="0.3 0 0"/>
  </joint>
</robot>
