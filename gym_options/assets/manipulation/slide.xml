<?xml version="1.0" encoding="utf-8"?>
<!-- A 1-DoF sliding knob (initsets InitSet-Slide): a rail fixed on the table and a carriage on a
     slide joint along the rail (local y axis) carrying a post with a bar knob that reaches
     11 cm from the post toward the robot (along local -x).
     q = 0 is the carriage at the -y end; sliding it means moving it to q = 0.12 m. -->
<mujoco model="slide">
  <asset>
    <material name="MatBase" rgba="0.30 0.32 0.38 1" specular="0.3" shininess="0.2"/>
    <material name="MatCarriage" rgba="0.15 0.45 0.80 1" specular="0.5" shininess="0.3"/>
    <material name="MatHandle" rgba="0.85 0.85 0.80 1" specular="1" shininess="0.6"/>
  </asset>
  <worldbody>
    <body>
      <body name="object">
        <geom name="rail" type="box" size="0.03 0.17 0.012" pos="0 0 0.012" material="MatBase" group="1" friction="1 0.005 0.0001"/>
        <geom name="stop_lo" type="box" size="0.035 0.008 0.02" pos="0 -0.178 0.02" material="MatBase" group="1"/>
        <geom name="stop_hi" type="box" size="0.035 0.008 0.02" pos="0 0.178 0.02" material="MatBase" group="1"/>
        <body name="slider" pos="0 -0.08 0.024">
          <inertial pos="0 0 0.03" mass="0.3" diaginertia="0.0005 0.0005 0.0005"/>
          <joint name="slide" type="slide" pos="0 0 0" axis="0 1 0" range="0 0.16" limited="true" damping="3" frictionloss="0.5"/>
          <geom name="carriage" type="box" size="0.035 0.03 0.012" pos="0 0 0.012" material="MatCarriage" group="1"/>
          <geom name="post" type="cylinder" fromto="0 0 0.024 0 0 0.1" size="0.009" material="MatCarriage" group="1"/>
          <geom name="handle" type="capsule" fromto="-0.11 0 0.113 0.005 0 0.113" size="0.014" material="MatHandle" group="1" friction="1.5 0.01 0.0001"/>
          <site name="handle" pos="-0.055 0 0.113" size="0.02" rgba="0 0 1 0"/>
        </body>
      </body>
      <site name="bottom_site" pos="0 0 0" rgba="0 0 0 0" size="0.005"/>
      <site name="top_site" pos="0 0 0.13" rgba="0 0 0 0" size="0.005"/>
      <site name="horizontal_radius_site" pos="0.05 0.18 0" rgba="0 0 0 0" size="0.1"/>
    </body>
  </worldbody>
</mujoco>
