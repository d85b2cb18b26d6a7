<!-- Two-link planar arm of Feng & Hu, Section V-B, robot 1 of Table I (the scene composer
     overwrites the inertials with each robot's own row). Vertical plane: task x = world x,
     task y = world z (up, against gravity). Hinge axis -y so that a positive angle turns
     x toward y: q = 0 is the link along task x, and the paper's S(q) and G(q) hold as printed.
     See README.md in this folder for every value and its source. -->
<mujoco model="arm">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="arm">
      <joint type="hinge" axis="0 -1 0" damping="0 0 0" armature="0" frictionloss="0"/>
      <geom type="capsule" size="0.06" contype="0" conaffinity="0" rgba="0.55 0.6 0.68 1"/>
      <site size="0.08" rgba="0.9 0.2 0.2 1"/>
      <general gaintype="fixed" biastype="affine" gainprm="1" biasprm="0 0 0" gear="1"/>
    </default>
  </default>

  <worldbody>
    <body name="link1" childclass="arm">
      <joint name="shoulder"/>
      <inertial pos="1.0 0 0" mass="1.5" diaginertia="0.50 0.50 0.50"/>
      <geom name="link1_geom" fromto="0 0 0 2.0 0 0"/>
      <body name="link2" pos="2.0 0 0">
        <joint name="elbow"/>
        <inertial pos="1.0 0 0" mass="1.3" diaginertia="0.43 0.43 0.43"/>
        <geom name="link2_geom" fromto="0 0 0 2.0 0 0" rgba="0.45 0.5 0.6 1"/>
        <site name="tip" pos="2.0 0 0"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="tau1" joint="shoulder" class="arm"/>
    <general name="tau2" joint="elbow" class="arm"/>
  </actuator>

  <sensor>
    <!-- measured end-effector position and velocity (world frame), read by the loop -->
    <framepos name="tip_pos" objtype="site" objname="tip"/>
    <framelinvel name="tip_vel" objtype="site" objname="tip"/>
  </sensor>
</mujoco>
