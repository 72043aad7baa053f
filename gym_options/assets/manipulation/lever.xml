<?xml version="1.0" encoding="utf-8"?>
<!-- A 1-DoF hinged lever (initsets InitSet-Lever): a base block, a crank arm on a horizontal
     hinge (local y axis) and a cross bar handle at its tip. At q = 0 the arm leans 0.6 rad
     toward -x (the robot); flipping it means rotating it to q = 1.0 (0.4 rad past vertical). -->
<mujoco model="lever">
  <asset>
    <material name="MatBase" rgba="0.30 0.32 0.38 1" specular="0.3" shininess="0.2"/>
    <material name="MatArm" rgba="0.80 0.25 0.15 1" specular="0.5" shininess="0.3"/>
    <material name="MatHandle" rgba="0.85 0.85 0.80 1" specular="1" shininess="0.6"/>
  </asset>
  <worldbody>
    <body>
      <body name="object">
        <geom name="base" type="box" size="0.05 0.10 0.035" pos="0 -0.02 0.035" material="MatBase" group="1" friction="1 0.005 0.0001"/>
        <geom name="pivot" type="cylinder" fromto="0 -0.125 0.09 0 -0.095 0.09" size="0.02" material="MatBase" group="1"/>
        <body name="lever" pos="0 -0.08 0.09" euler="0 -0.6 0">
          <inertial pos="0 0.04 0.12" mass="0.25" diaginertia="0.0015 0.0015 0.0004"/>
          <joint name="hinge" type="hinge" pos="0 0 0" axis="0 1 0" range="0 1.2" limited="true" damping="0.5" frictionloss="0.3"/>
          <geom name="arm" type="capsule" fromto="0 0.005 0 0 0.005 0.18" size="0.012" material="MatArm" group="1"/>
          <geom name="handle" type="capsule" fromto="0 0.005 0.18 0 0.165 0.18" size="0.014" material="MatHandle" group="1" friction="1.5 0.01 0.0001"/>
          <site name="handle" pos="0 0.095 0.18" size="0.02" rgba="0 0 1 0"/>
        </body>
      </body>
      <site name="bottom_site" pos="0 0 0" rgba="0 0 0 0" size="0.005"/>
      <site name="top_site" pos="0 0 0.3" rgba="0 0 0 0" size="0.005"/>
      <site name="horizontal_radius_site" pos="0.1 0.1 0" rgba="0 0 0 0" size="0.1"/>
    </body>
  </worldbody>
</mujoco>
