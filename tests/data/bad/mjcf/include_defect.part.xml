<mujoco><option timestep="nan"/></mujoco>
