<!-- Scene for reach: the robot and a goal marker (a mocap body without collision). -->
<mujoco model="hwm_reach">
  <include file="common.xml"/>
  <include file="h1.xml"/>
  <worldbody>
    <body name="goal_marker" mocap="true" pos="1 0 1">
      <geom name="goal_marker" type="sphere" size="0.05" contype="0" conaffinity="0" rgba="0.9 0.2 0.2 0.8"/>
    </body>
  </worldbody>
</mujoco>
