<!-- Shared scene settings: HumanoidBench's physics (2 ms, Newton, Euler), floor, light, look.
     The floor has contype/conaffinity 0: it touches the robot through the explicit pairs in h1.xml. -->
<mujoco>
  <option timestep="0.002" solver="Newton" iterations="50" ls_iterations="20" cone="pyramidal">
    <!-- Euler's implicit joint damping buys nothing at 2 ms with damping 1 and costs ~7% speed. -->
    <flag eulerdamp="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480" azimuth="120" elevation="-20"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.45 0.6 0.8" rgb2="0.1 0.12 0.16" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.22 0.26 0.30" rgb2="0.30 0.34 0.38" width="512" height="512" mark="edge" markrgb="0.5 0.5 0.5"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 6" dir="0.2 0.3 -1" directional="true" castshadow="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
