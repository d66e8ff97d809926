<!-- The pendulum on a cart of acados' getting-started example (systems.pendulum_on_cart): a 1 kg
     cart on a frictionless rail, a 0.1 kg point mass at the end of a massless 0.8 m pole, a force
     on the cart. The hinge turns about -y so that the tip sits at (p - l sin(theta), l cos(theta)),
     theta = 0 upright. Inertials are given explicitly (geoms are visual only); RK4 at 2 ms. -->
<mujoco model="cartpole">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.002" integrator="RK4" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="rail" type="box" size="5 0.02 0.01" pos="0 0 -0.06" contype="0" conaffinity="0"/>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0" damping="0" armature="0" limited="false"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
      <geom name="cart" type="box" size="0.1 0.05 0.05" contype="0" conaffinity="0"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 -1 0" damping="0" armature="0" limited="false"/>
        <inertial pos="0 0 0.8" mass="0.1" diaginertia="1e-9 1e-9 1e-9"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 0.8" size="0.01" contype="0" conaffinity="0"/>
        <geom name="tip" type="sphere" pos="0 0 0.8" size="0.04" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="slider" gear="1" ctrllimited="true" ctrlrange="-80 80"/>
  </actuator>
</mujoco>
