<!--
  HWM H1: an H1-like humanoid written for this project (no meshes, nothing downloaded).

  Provenance: link offsets, joint axes and ranges, link masses and centres of mass follow the
  published Unitree H1 figures (the H1 URDF as mirrored in MuJoCo Menagerie `unitree_h1` and in
  HumanoidBench's `h1_pos.xml`); actuator gains (kp/kv/force limits), joint damping 1 and armature
  0.1 follow HumanoidBench's `h1_pos.xml`. Collision geometry is ours: capsules, boxes and spheres
  sized to the H1 links. Diagonal inertias are approximations of the published tensors. The
  shoulder's 25 degree mounting tilt is dropped (shoulder pitch axes are parallel to y).
  Contacts: self-collisions are disabled. Floor contacts are the explicit pairs below (each foot
  touches the floor through three spheres, two at the toe and one at the heel: fewer contact
  points than a flat box, the same support); robot geoms (contype 1) also collide with scene geoms
  of conaffinity 1 (the door, walls). The foot box is visual only. Scenes must name their floor
  geom "floor".
-->
<mujoco model="hwm_h1">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="h1">
      <joint damping="1" armature="0.1" frictionloss="0"/>
      <geom contype="1" conaffinity="0" condim="3" friction="1 0.005 0.0001" density="0"
            group="0" rgba="0.74 0.76 0.80 1"/>
      <site group="4" size="0.01"/>
      <default class="hip">
        <joint/>
        <position kp="200" kv="5" forcerange="-200 200"/>
      </default>
      <default class="knee">
        <position kp="300" kv="6" forcerange="-300 300"/>
      </default>
      <default class="ankle">
        <position kp="40" kv="2" forcerange="-40 40"/>
      </default>
      <default class="torso">
        <position kp="300" kv="6" forcerange="-200 200"/>
      </default>
      <default class="shoulder">
        <position kp="100" kv="2" forcerange="-40 40"/>
      </default>
      <default class="arm">
        <position kp="100" kv="2" forcerange="-18 18"/>
      </default>
      <default class="dark">
        <geom rgba="0.20 0.22 0.26 1"/>
      </default>
      <default class="foot">
        <geom rgba="0.15 0.15 0.17 1"/>
      </default>
      <default class="foot_visual">
        <geom contype="0" conaffinity="0" group="1" rgba="0.15 0.15 0.17 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="pelvis" pos="0 0 0.98" childclass="h1">
      <camera name="track" mode="trackcom" pos="-2.2 -2.6 0.6" xyaxes="0.766 -0.643 0 0.109 0.130 0.979"/>
      <inertial pos="-0.0002 0.00004 -0.04522" mass="5.39" diaginertia="0.0490 0.0446 0.0082"/>
      <freejoint name="root"/>
      <site name="imu" pos="0 0 0"/>
      <geom name="pelvis" type="box" size="0.07 0.13 0.06" pos="0 0 -0.05" class="dark"/>

      <!-- left leg -->
      <body name="left_hip_yaw_link" pos="0 0.0875 -0.1742">
        <inertial pos="-0.04923 0.0001 0.0072" mass="2.244" diaginertia="0.0026 0.0030 0.0023"/>
        <joint name="left_hip_yaw" axis="0 0 1" range="-0.43 0.43"/>
        <body name="left_hip_roll_link" pos="0.039468 0 0">
          <inertial pos="-0.0058 -0.00319 -0.00009" mass="2.232" diaginertia="0.0021 0.0022 0.0024"/>
          <joint name="left_hip_roll" axis="1 0 0" range="-0.43 0.43"/>
          <body name="left_hip_pitch_link" pos="0 0.11536 0">
            <inertial pos="0.00746 -0.02346 -0.08193" mass="4.152" diaginertia="0.0826 0.0816 0.0060"/>
            <joint name="left_hip_pitch" axis="0 1 0" range="-3.14 2.53"/>
            <geom name="left_thigh" type="capsule" fromto="0 0 -0.06 0 0 -0.34" size="0.065"/>
            <body name="left_knee_link" pos="0 0 -0.4">
              <inertial pos="-0.00136 -0.00512 -0.1384" mass="1.721" diaginertia="0.0122 0.0125 0.0021"/>
              <joint name="left_knee" axis="0 1 0" range="-0.26 2.05"/>
              <geom name="left_shin" type="capsule" fromto="0 0 -0.04 0 0 -0.34" size="0.05" class="dark"/>
              <body name="left_ankle_link" pos="0 0 -0.4">
                <inertial pos="0.04257 0 -0.04467" mass="0.446" diaginertia="0.0002 0.0016 0.0017"/>
                <joint name="left_ankle" axis="0 1 0" range="-0.87 0.52"/>
                <geom name="left_foot" type="box" size="0.11 0.035 0.015" pos="0.04 0 -0.045" class="foot_visual"/>
                <geom name="left_toe_left" type="sphere" size="0.02" pos="0.14 0.03 -0.049" class="foot"/>
                <geom name="left_toe_right" type="sphere" size="0.02" pos="0.14 -0.03 -0.049" class="foot"/>
                <geom name="left_heel" type="sphere" size="0.02" pos="-0.06 0 -0.049" class="foot"/>
                <site name="left_foot" pos="0.04 0 -0.05"/>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- right leg -->
      <body name="right_hip_yaw_link" pos="0 -0.0875 -0.1742">
        <inertial pos="-0.04923 -0.0001 0.0072" mass="2.244" diaginertia="0.0026 0.0030 0.0023"/>
        <joint name="right_hip_yaw" axis="0 0 1" range="-0.43 0.43"/>
        <body name="right_hip_roll_link" pos="0.039468 0 0">
          <inertial pos="-0.0058 0.00319 -0.00009" mass="2.232" diaginertia="0.0021 0.0022 0.0024"/>
          <joint name="right_hip_roll" axis="1 0 0" range="-0.43 0.43"/>
          <body name="right_hip_pitch_link" pos="0 -0.11536 0">
            <inertial pos="0.00746 0.02346 -0.08193" mass="4.152" diaginertia="0.0826 0.0816 0.0060"/>
            <joint name="right_hip_pitch" axis="0 1 0" range="-3.14 2.53"/>
            <geom name="right_thigh" type="capsule" fromto="0 0 -0.06 0 0 -0.34" size="0.065"/>
            <body name="right_knee_link" pos="0 0 -0.4">
              <inertial pos="-0.00136 0.00512 -0.1384" mass="1.721" diaginertia="0.0122 0.0125 0.0021"/>
              <joint name="right_knee" axis="0 1 0" range="-0.26 2.05"/>
              <geom name="right_shin" type="capsule" fromto="0 0 -0.04 0 0 -0.34" size="0.05" class="dark"/>
              <body name="right_ankle_link" pos="0 0 -0.4">
                <inertial pos="0.04257 0 -0.04467" mass="0.446" diaginertia="0.0002 0.0016 0.0017"/>
                <joint name="right_ankle" axis="0 1 0" range="-0.87 0.52"/>
                <geom name="right_foot" type="box" size="0.11 0.035 0.015" pos="0.04 0 -0.045" class="foot_visual"/>
                <geom name="right_toe_left" type="sphere" size="0.02" pos="0.14 0.03 -0.049" class="foot"/>
                <geom name="right_toe_right" type="sphere" size="0.02" pos="0.14 -0.03 -0.049" class="foot"/>
                <geom name="right_heel" type="sphere" size="0.02" pos="-0.06 0 -0.049" class="foot"/>
                <site name="right_foot" pos="0.04 0 -0.05"/>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- torso, head and arms -->
      <body name="torso_link" pos="0 0 0">
        <inertial pos="0.000489 0.002797 0.20484" mass="17.789" diaginertia="0.4873 0.4096 0.1278"/>
        <joint name="torso" axis="0 0 1" range="-2.35 2.35"/>
        <geom name="torso" type="box" size="0.09 0.15 0.17" pos="0 0 0.25"/>
        <geom name="head" type="sphere" size="0.09" pos="0.02 0 0.6" class="dark"/>
        <site name="head" pos="0 0 0.7"/>

        <body name="left_shoulder_pitch_link" pos="0.0055 0.15535 0.42999">
          <inertial pos="0.005045 0.053657 -0.015715" mass="1.033" diaginertia="0.0013 0.0009 0.0010"/>
          <joint name="left_shoulder_pitch" axis="0 1 0" range="-2.87 2.87"/>
          <body name="left_shoulder_roll_link" pos="-0.0055 0.0565 -0.0165">
            <inertial pos="0.000679 0.00115 -0.094076" mass="0.793" diaginertia="0.0016 0.0017 0.0010"/>
            <joint name="left_shoulder_roll" axis="1 0 0" range="-0.34 3.11"/>
            <body name="left_shoulder_yaw_link" pos="0 0 -0.1343">
              <inertial pos="0.01365 0.002767 -0.16266" mass="0.839" diaginertia="0.0037 0.0041 0.0007"/>
              <joint name="left_shoulder_yaw" axis="0 0 1" range="-1.3 4.45"/>
              <geom name="left_upper_arm" type="capsule" fromto="0 0 0.1 0.0185 0 -0.198" size="0.045"/>
              <body name="left_elbow_link" pos="0.0185 0 -0.198">
                <inertial pos="0.15908 -0.000144 -0.015776" mass="0.669" diaginertia="0.0004 0.0060 0.0060"/>
                <joint name="left_elbow" axis="0 1 0" range="-1.25 2.61"/>
                <geom name="left_forearm" type="capsule" fromto="0 0 0 0.31 0 0" size="0.04" class="dark"/>
                <site name="left_hand" pos="0.31 0 0"/>
              </body>
            </body>
          </body>
        </body>

        <body name="right_shoulder_pitch_link" pos="0.0055 -0.15535 0.42999">
          <inertial pos="0.005045 -0.053657 -0.015715" mass="1.033" diaginertia="0.0013 0.0009 0.0010"/>
          <joint name="right_shoulder_pitch" axis="0 1 0" range="-2.87 2.87"/>
          <body name="right_shoulder_roll_link" pos="-0.0055 -0.0565 -0.0165">
            <inertial pos="0.000679 -0.00115 -0.094076" mass="0.793" diaginertia="0.0016 0.0017 0.0010"/>
            <joint name="right_shoulder_roll" axis="1 0 0" range="-3.11 0.34"/>
            <body name="right_shoulder_yaw_link" pos="0 0 -0.1343">
              <inertial pos="0.01365 -0.002767 -0.16266" mass="0.839" diaginertia="0.0037 0.0041 0.0007"/>
              <joint name="right_shoulder_yaw" axis="0 0 1" range="-4.45 1.3"/>
              <geom name="right_upper_arm" type="capsule" fromto="0 0 0.1 0.0185 0 -0.198" size="0.045"/>
              <body name="right_elbow_link" pos="0.0185 0 -0.198">
                <inertial pos="0.15908 0.000144 -0.015776" mass="0.669" diaginertia="0.0004 0.0060 0.0060"/>
                <joint name="right_elbow" axis="0 1 0" range="-1.25 2.61"/>
                <geom name="right_forearm" type="capsule" fromto="0 0 0 0.31 0 0" size="0.04" class="dark"/>
                <site name="right_hand" pos="0.31 0 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair geom1="floor" geom2="pelvis"/>
    <pair geom1="floor" geom2="left_thigh"/>
    <pair geom1="floor" geom2="left_shin"/>
    <pair geom1="floor" geom2="left_toe_left"/>
    <pair geom1="floor" geom2="left_toe_right"/>
    <pair geom1="floor" geom2="left_heel"/>
    <pair geom1="floor" geom2="right_thigh"/>
    <pair geom1="floor" geom2="right_shin"/>
    <pair geom1="floor" geom2="right_toe_left"/>
    <pair geom1="floor" geom2="right_toe_right"/>
    <pair geom1="floor" geom2="right_heel"/>
    <pair geom1="floor" geom2="torso"/>
    <pair geom1="floor" geom2="head"/>
    <pair geom1="floor" geom2="left_upper_arm"/>
    <pair geom1="floor" geom2="left_forearm"/>
    <pair geom1="floor" geom2="right_upper_arm"/>
    <pair geom1="floor" geom2="right_forearm"/>
  </contact>

  <!-- H1 actuator order: left leg, right leg, torso, left arm, right arm. -->
  <actuator>
    <position name="left_hip_yaw" joint="left_hip_yaw" class="hip" ctrlrange="-0.43 0.43"/>
    <position name="left_hip_roll" joint="left_hip_roll" class="hip" ctrlrange="-0.43 0.43"/>
    <position name="left_hip_pitch" joint="left_hip_pitch" class="hip" ctrlrange="-3.14 2.53"/>
    <position name="left_knee" joint="left_knee" class="knee" ctrlrange="-0.26 2.05"/>
    <position name="left_ankle" joint="left_ankle" class="ankle" ctrlrange="-0.87 0.52"/>
    <position name="right_hip_yaw" joint="right_hip_yaw" class="hip" ctrlrange="-0.43 0.43"/>
    <position name="right_hip_roll" joint="right_hip_roll" class="hip" ctrlrange="-0.43 0.43"/>
    <position name="right_hip_pitch" joint="right_hip_pitch" class="hip" ctrlrange="-3.14 2.53"/>
    <position name="right_knee" joint="right_knee" class="knee" ctrlrange="-0.26 2.05"/>
    <position name="right_ankle" joint="right_ankle" class="ankle" ctrlrange="-0.87 0.52"/>
    <position name="torso" joint="torso" class="torso" ctrlrange="-2.35 2.35"/>
    <position name="left_shoulder_pitch" joint="left_shoulder_pitch" class="shoulder" ctrlrange="-2.87 2.87"/>
    <position name="left_shoulder_roll" joint="left_shoulder_roll" class="shoulder" ctrlrange="-0.34 3.11"/>
    <position name="left_shoulder_yaw" joint="left_shoulder_yaw" class="arm" ctrlrange="-1.3 4.45"/>
    <position name="left_elbow" joint="left_elbow" class="arm" ctrlrange="-1.25 2.61"/>
    <position name="right_shoulder_pitch" joint="right_shoulder_pitch" class="shoulder" ctrlrange="-2.87 2.87"/>
    <position name="right_shoulder_roll" joint="right_shoulder_roll" class="shoulder" ctrlrange="-3.11 0.34"/>
    <position name="right_shoulder_yaw" joint="right_shoulder_yaw" class="arm" ctrlrange="-4.45 1.3"/>
    <position name="right_elbow" joint="right_elbow" class="arm" ctrlrange="-1.25 2.61"/>
  </actuator>
</mujoco>
