<?xml version="1.0"?>
<!--
  A 6-DOF Cartesian (gantry) robot of the AFMA6 family, as the paper's platform: three prismatic
  axes (world x, y, z), then a three-axis wrist (q4 about the vertical, q5 tilt about the
  horizontal x axis, q6 roll about the tool axis), then the effector flange and the camera.
  World frame: z up.  At q = 0 the effector looks horizontally along world +y, upright:
  effector (and camera) x = world x (image right), y = world -z (image down), z = world +y.
  Joint limits: the AFMA6 family's published ones (ViSP's model); velocity limits 0.2 m/s and
  0.7 rad/s per axis (ViSP's robot defaults; the AFMA6's own are not published).
  The camera joint's origin is replaced at load time by calibration/hand_eye.toml.
  Links carry no inertial offset, so each link's centre-of-mass frame is its URDF frame.
-->
<robot name="afma6">
  <link name="base"><inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="carriage_x"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="carriage_y"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="wrist_centre"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="wrist_1"><inertial><mass value="0.5"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="wrist_2"><inertial><mass value="0.5"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="flange"><inertial><mass value="0.5"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="effector"><inertial><mass value="0.1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="camera"><inertial><mass value="0.1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>

  <joint name="q1" type="prismatic">
    <parent link="base"/><child link="carriage_x"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.75" upper="0.60" velocity="0.2" effort="1000"/>
  </joint>
  <joint name="q2" type="prismatic">
    <parent link="carriage_x"/><child link="carriage_y"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.65" upper="0.67" velocity="0.2" effort="1000"/>
  </joint>
  <joint name="q3" type="prismatic">
    <parent link="carriage_y"/><child link="wrist_centre"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.50" upper="0.46" velocity="0.2" effort="1000"/>
  </joint>
  <joint name="q4" type="revolute">
    <parent link="wrist_centre"/><child link="wrist_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.73" upper="2.73" velocity="0.7" effort="100"/>
  </joint>
  <joint name="q5" type="revolute">
    <parent link="wrist_1"/><child link="wrist_2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.30" upper="2.48" velocity="0.7" effort="100"/>
  </joint>
  <joint name="q6" type="revolute">
    <parent link="wrist_2"/><child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.59" upper="1.59" velocity="0.7" effort="100"/>
  </joint>
  <!-- the effector frame in the camera convention: x right, y down, z forward -->
  <joint name="effector_joint" type="fixed">
    <parent link="flange"/><child link="effector"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <joint name="camera_joint" type="fixed">
    <parent link="effector"/><child link="camera"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
