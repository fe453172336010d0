<?xml version="1.0"?>
<!-- hct's own description of the JAKA Zu7, written from the joint table and the collision-mesh
     bounding boxes in shared/data/robots/jaka_zu7.md (the maker's files are not redistributed).
     Collision geometry: one box per link, the axis-aligned bounding box of the maker's collision
     mesh in the link's own frame, so it contains that mesh. Velocity limits: the URDF's 3.14 rad/s. -->
<robot name="jaka_zu7">
  <link name="Link_0">
    <collision><origin xyz="0 0 0.02" rpy="0 0 0"/><geometry><box size="0.164 0.158 0.04"/></geometry></collision>
  </link>
  <link name="Link_1">
    <collision><origin xyz="0 0.00075 -0.00135" rpy="0 0 0"/><geometry><box size="0.125 0.1265 0.1577"/></geometry></collision>
  </link>
  <link name="Link_2">
    <collision><origin xyz="0.18 0 -0.1428" rpy="0 0 0"/><geometry><box size="0.485 0.125 0.1576"/></geometry></collision>
  </link>
  <link name="Link_3">
    <collision><origin xyz="0.14335 0 -0.007" rpy="0 0 0"/><geometry><box size="0.4047 0.118 0.125"/></geometry></collision>
  </link>
  <link name="Link_4">
    <collision><origin xyz="0 -0.0055 0.00165" rpy="0 0 0"/><geometry><box size="0.0844 0.125 0.0877"/></geometry></collision>
  </link>
  <link name="Link_5">
    <collision><origin xyz="0 -0.00355 -0.00165" rpy="0 0 0"/><geometry><box size="0.0844 0.1431 0.0877"/></geometry></collision>
  </link>
  <link name="Link_6">
    <collision><origin xyz="0 -0.00025 -0.0195" rpy="0 0 0"/><geometry><box size="0.081 0.0815 0.039"/></geometry></collision>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="Link_0"/><child link="Link_1"/>
    <origin xyz="0 0 0.12015" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28" upper="6.28" velocity="3.14" effort="0"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="Link_1"/><child link="Link_2"/>
    <origin xyz="0 0 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.48" upper="4.62" velocity="3.14" effort="0"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="Link_2"/><child link="Link_3"/>
    <origin xyz="0.36 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" velocity="3.14" effort="0"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="Link_3"/><child link="Link_4"/>
    <origin xyz="0.30353 0 -0.11501" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.48" upper="4.62" velocity="3.14" effort="0"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="Link_4"/><child link="Link_5"/>
    <origin xyz="0 -0.1135 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28" upper="6.28" velocity="3.14" effort="0"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="Link_5"/><child link="Link_6"/>
    <origin xyz="0 0.107 0" rpy="-1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28" upper="6.28" velocity="3.14" effort="0"/>
  </joint>
</robot>
