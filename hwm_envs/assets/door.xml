<!--
  Scene for door: a push door with a lever latch 0.8 m ahead of the robot, in a wall.

  The panel (0.05 x 0.96 x 1.98 m, 57 kg) hangs on a vertical spring hinge at its y = -0.5 edge
  and swings away from the robot (+x) for positive angles. The lever handle near the free edge
  turns about the door normal; pressing it down is a positive angle. The latch is the equality
  constraint `latch` (door angle held at 0), switched off by the task while the handle is turned
  past the latch angle, and re-engaged only once the door is closed again.
  Door geoms collide with the robot only (conaffinity 1 against robot contype 1).
-->
<mujoco model="hwm_door">
  <include file="common.xml"/>
  <include file="h1.xml"/>
  <default>
    <default class="scenery">
      <geom contype="0" conaffinity="1" condim="3" rgba="0.55 0.55 0.58 1"/>
    </default>
  </default>
  <worldbody>
    <!-- frame posts, lintel and walls on the door's plane -->
    <geom name="post_hinge_side" class="scenery" type="box" pos="0.825 -0.62 1.1" size="0.05 0.1 1.1"/>
    <geom name="post_latch_side" class="scenery" type="box" pos="0.825 0.57 1.1" size="0.05 0.09 1.1"/>
    <geom name="lintel" class="scenery" type="box" pos="0.825 -0.025 2.1" size="0.05 0.505 0.1"/>
    <geom name="wall_left" class="scenery" type="box" pos="0.825 2.16 1.1" size="0.05 1.5 1.1" rgba="0.75 0.72 0.66 1"/>
    <geom name="wall_right" class="scenery" type="box" pos="0.825 -2.22 1.1" size="0.05 1.5 1.1" rgba="0.75 0.72 0.66 1"/>

    <body name="door" pos="0.8 -0.5 0">
      <joint name="door_hinge" type="hinge" axis="0 0 -1" range="0 1.4" stiffness="50" damping="5"/>
      <geom name="door_panel" class="scenery" type="box" pos="0.025 0.49 1.0" size="0.025 0.48 0.99"
            density="600" rgba="0.52 0.36 0.22 1"/>
      <body name="door_handle" pos="0 0.88 1.05" gravcomp="1">
        <inertial pos="-0.06 -0.05 0" mass="0.3" diaginertia="0.0005 0.0002 0.0005"/>
        <joint name="door_handle_hinge" type="hinge" axis="1 0 0" range="0 1.4" stiffness="2" damping="0.05"/>
        <geom name="handle_spindle" class="scenery" type="capsule" fromto="0 0 0 -0.07 0 0" size="0.012" rgba="0.8 0.8 0.82 1"/>
        <geom name="handle_lever" class="scenery" type="capsule" fromto="-0.07 0 0 -0.07 -0.13 0" size="0.018" rgba="0.8 0.8 0.82 1"/>
        <site name="handle_grip" pos="-0.07 -0.08 0" size="0.01" group="4"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint name="latch" joint1="door_hinge" polycoef="0 0 0 0 0" solref="0.005 1"/>
  </equality>
</mujoco>
