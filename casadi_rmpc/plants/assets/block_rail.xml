<!-- A 1 kg block sliding without friction on a rail, pushed by a force actuator: the double
     integrator of P-2.25 / the true model of P-2.54 once sampled with a zero-order hold. -->
<mujoco model="block_rail">
  <option timestep="0.01" integrator="Euler" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="rail" type="box" size="10 0.05 0.01" pos="0 0 -0.11" contype="0" conaffinity="0"/>
    <body name="block" pos="0 0 0">
      <joint name="slide" type="slide" axis="1 0 0" damping="0" armature="0"/>
      <geom name="block" type="box" size="0.1 0.1 0.1" mass="1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="push" joint="slide" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
