<!-- The paper's three-link arm (urdf/three_link_arm.urdf) as MJCF (tests: MJCF loading). -->
<mujoco model="three_link_arm">
  <compiler angle="radian"/>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="joint1" type="hinge" axis="1 0 0" range="-3.14159265 3.14159265"
             limited="true" actuatorfrcrange="-1000 1000"/>
      <inertial pos="0 0.25 0" mass="1.0" diaginertia="43.33e-3 1e-4 43.33e-3"/>
      <geom type="cylinder" fromto="0 0 0 0 0.5 0" size="0.02"/>
      <body name="link2" pos="0 0.5 0">
        <joint name="joint2" type="hinge" axis="1 0 0" range="-3.14159265 3.14159265"
               limited="true" actuatorfrcrange="-1000 1000"/>
        <inertial pos="0 0.2 0" mass="0.7" diaginertia="25.08e-3 1e-4 25.08e-3"/>
        <geom type="cylinder" fromto="0 0 0 0 0.4 0" size="0.018"/>
        <body name="link3" pos="0 0.4 0">
          <joint name="joint3" type="hinge" axis="1 0 0" range="-3.14159265 3.14159265"
                 limited="true" actuatorfrcrange="-1000 1000"/>
          <inertial pos="0 0.15 0" mass="1.4" diaginertia="32.67e-3 1e-4 32.67e-3"/>
          <geom type="cylinder" fromto="0 0 0 0 0.3 0" size="0.016"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
