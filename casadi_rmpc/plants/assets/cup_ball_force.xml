<!-- Planar cup-and-ball of Ch. 9 (casadi_rmpc). Built from the facts of the author's public
     simulation (planar x-z, gravity -9.81, physics step 0.002 s, cup on slide joints x and z with
     damping 5e-4, a U of three capsules, string anchor at (0, 0, -0.09), a target box at (0, 0, -0.05),
     a 0.005 kg ball on slide joints x and z, a spatial tendon limited to [0, 0.43] m).
     This variant is actuated by forces on the cup (ours: the NLP (9.3) plans forces F). The force
     limit is wide (1000 N): the swing-up bounds its own forces, and the catch's velocity servo needs
     the velocity authority that Assumption 9.3 grants the manipulator. -->
<mujoco model="cup_ball_force">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="cup" pos="0 0 0.6">
      <joint name="cup_x" type="slide" axis="1 0 0" damping="5e-4"/>
      <joint name="cup_z" type="slide" axis="0 0 1" damping="5e-4"/>
      <geom name="cup_left" type="capsule" fromto="-0.03 0 -0.08 -0.02 0 -0.09" size="0.008"/>
      <geom name="cup_bottom" type="capsule" fromto="-0.02 0 -0.09 0.02 0 -0.09" size="0.008" mass="1"/>
      <geom name="cup_right" type="capsule" fromto="0.02 0 -0.09 0.03 0 -0.08" size="0.008"/>
      <site name="anchor" pos="0 0 -0.09" size="0.002"/>
      <site name="target" type="box" pos="0 0 -0.05" size="0.075 0.006 0.005"/>
    </body>
    <body name="ball" pos="0 0 0.08">
      <joint name="ball_x" type="slide" axis="1 0 0"/>
      <joint name="ball_z" type="slide" axis="0 0 1"/>
      <geom name="ball_geom" type="sphere" size="0.0525" mass="0.005" condim="6" friction="0.5 0.001 0.001"
            solref="-5000 -55.5" solimp="0.5 0.9 0.01"/>
      <site name="ball_site" pos="0 0 0" size="0.002"/>
    </body>
  </worldbody>
  <tendon>
    <spatial name="string" limited="true" range="0 0.43" width="0.001" solreflimit="0.004 1">
      <site site="anchor"/>
      <site site="ball_site"/>
    </spatial>
  </tendon>
  <actuator>
    <motor name="force_x" joint="cup_x" gear="1" ctrllimited="true" ctrlrange="-1000 1000"/>
    <motor name="force_z" joint="cup_z" gear="1" ctrllimited="true" ctrlrange="-1000 1000"/>
  </actuator>
</mujoco>
