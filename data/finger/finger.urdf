<?xml version="1.0"?>
<!-- Finger end effector for cloth flattening: a cylinder ending in a ball, bolted to the
     Panda flange (panda_link8) in place of the hand, plus an eye-in-hand RGB-D camera
     (RealSense D435-sized box) on a bracket beside the finger.

     Frames (all rigid):
       finger_base     the flange plate; its z axis is the flange z axis (along the finger),
                       rotated -45 deg about z like the Franka hand.
       finger_tip      tool frame at the ball centre, axes parallel to finger_base.
       camera_optical  camera optical frame, OpenCV convention (z forward along the finger,
                       x right, y down in the image). Its pose in finger_tip is tool_T_cam.
     The robot_model module splices this file onto the arm and reads tool_T_cam from the
     joint "camera_optical_joint" below, so that joint is the one place to change it. -->
<robot name="flatten_finger">
  <link name="finger_base">
    <inertial>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="2e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.031" length="0.01"/></geometry>
      <material name="finger_grey"><color rgba="0.55 0.55 0.58 1"/></material>
    </visual>
    <visual>
      <!-- camera bracket, from the flange plate out to the camera -->
      <origin xyz="0 -0.05 0.012" rpy="0 0 0"/>
      <geometry><box size="0.03 0.05 0.004"/></geometry>
      <material name="finger_grey"/>
    </visual>
  </link>

  <link name="finger_rod">
    <!-- aluminium-like rod, 0.02 m diameter, 0.10 m from the flange plate to the ball centre -->
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="7e-5" ixy="0" ixz="0" iyy="7e-5" iyz="0" izz="4e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.10"/></geometry>
      <material name="finger_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><sphere radius="0.0125"/></geometry>
      <material name="finger_ball"><color rgba="0.85 0.85 0.82 1"/></material>
    </visual>
    <!-- Only the ball collides: it is the part that touches cloth and table. -->
    <collision>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><sphere radius="0.0125"/></geometry>
    </collision>
  </link>

  <joint name="finger_rod_joint" type="fixed">
    <parent link="finger_base"/>
    <child link="finger_rod"/>
    <origin xyz="0 0 0.01" rpy="0 0 0"/>
  </joint>

  <link name="finger_tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/>
    </inertial>
  </link>

  <joint name="finger_tip_joint" type="fixed">
    <parent link="finger_rod"/>
    <child link="finger_tip"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
  </joint>

  <!-- Eye-in-hand camera: optical centre 0.07 m beside the finger axis (towards tool -y,
       i.e. towards the top of the image), 0.09 m behind the ball centre, looking along the
       finger. With a 60 deg field of view the ball stays just outside the image. -->
  <link name="camera_optical">
    <inertial>
      <origin xyz="0 0 -0.0125" rpy="0 0 0"/>
      <mass value="0.07"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="5e-5" iyz="0" izz="5e-5"/>
    </inertial>
    <visual>
      <!-- D435 body, 90 x 25 x 25 mm, entirely behind the optical centre -->
      <origin xyz="0 0 -0.0135" rpy="0 0 0"/>
      <geometry><box size="0.090 0.025 0.025"/></geometry>
      <material name="camera_black"><color rgba="0.08 0.08 0.09 1"/></material>
    </visual>
  </link>

  <joint name="camera_optical_joint" type="fixed">
    <parent link="finger_tip"/>
    <child link="camera_optical"/>
    <origin xyz="0 -0.07 -0.09" rpy="0 0 0"/>
  </joint>
</robot>
