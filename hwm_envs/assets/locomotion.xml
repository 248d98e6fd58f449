<!-- Scene for stand, walk and run: the robot on an open floor. -->
<mujoco model="hwm_locomotion">
  <include file="common.xml"/>
  <include file="h1.xml"/>
</mujoco>
