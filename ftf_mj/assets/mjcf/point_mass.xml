<!-- Point-mass follower of Feng & Hu, Section V-A: 1 kg, planar (x, y) slides, so that
     x'' = applied force exactly (the paper's x_{i,2}' = f'theta + g u_a + d is applied as
     actuator force + qfrc_applied). Gravity (-z) does not act on the x/y slides. -->
<mujoco model="point_mass">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="agent">
      <joint type="slide" damping="0 0 0" armature="0" frictionloss="0"/>
      <geom type="sphere" size="0.12" contype="0" conaffinity="0" rgba="0.2 0.45 0.85 1"/>
      <general gaintype="fixed" biastype="affine" gainprm="1" biasprm="0 0 0" gear="1"/>
    </default>
  </default>

  <worldbody>
    <body name="body" childclass="agent">
      <joint name="x" axis="1 0 0"/>
      <joint name="y" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
      <geom name="geom"/>
    </body>
  </worldbody>

  <actuator>
    <general name="fx" joint="x" class="agent"/>
    <general name="fy" joint="y" class="agent"/>
  </actuator>
</mujoco>
