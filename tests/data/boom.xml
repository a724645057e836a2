<mujoco model="boom">
  <option timestep="0.01"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="torso" pos="0 0 0.5">
      <freejoint name="root"/>
      <geom type="sphere" size="0.1" mass="1"/>
      <body name="leg_a" pos="0.1 0 0">
        <joint name="hip_a" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.02" mass="0.1"/>
      </body>
      <body name="leg_b" pos="-0.1 0 0">
        <joint name="hip_b" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 -0.2 0 0" size="0.02" mass="0.1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="hip_a" gear="1e14" ctrllimited="true" ctrlrange="-1 1"/>
    <motor joint="hip_b" gear="1e14" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
