<!-- A spatial 3-joint arm (base yaw, shoulder and elbow pitch) with a held wrist joint and a tip site:
     an MJCF-only arm (robot.model = "mjcf"; configs/arm3_circle.toml). -->
<mujoco model="arm3">
  <compiler angle="radian"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <joint name="yaw" type="hinge" axis="0 0 1" range="-3 3" limited="true"/>
      <inertial pos="0 0 0.05" mass="2.0" diaginertia="0.01 0.01 0.01"/>
      <body name="upper" pos="0 0 0.1">
        <joint name="shoulder" type="hinge" axis="0 1 0" range="-2.5 2.5" limited="true"/>
        <inertial pos="0.2 0 0" mass="1.5" diaginertia="0.002 0.02 0.02"/>
        <body name="fore" pos="0.4 0 0">
          <joint name="elbow" type="hinge" axis="0 1 0" range="-2.8 2.8" limited="true"/>
          <inertial pos="0.15 0 0" mass="1.0" diaginertia="0.001 0.008 0.008"/>
          <body name="hand" pos="0.3 0 0">
            <joint name="wrist" type="hinge" axis="1 0 0" range="-3 3" limited="true"/>
            <inertial pos="0.03 0 0" mass="0.3" diaginertia="0.0003 0.0003 0.0003"/>
            <site name="tip" pos="0.06 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
