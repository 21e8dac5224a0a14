<!-- rina-logs Go1 model: written for this project from Unitree's published link figures.
     Every number and where it comes from is listed in SOURCES.md beside this file.
     The same file is the nominal model for Pinocchio (buildModelFromMJCF + free flyer)
     and the simulated plant of the MuJoCo twin. Keep it free of passive effects
     (damping, frictionloss, armature, springs): the nominal model has none, and the
     twin adds such effects only through a plant variant (the twin option "plant"). -->
<mujoco model="go1">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" cone="elliptic" impratio="10"/>

  <default>
    <default class="go1">
      <joint damping="0" armature="0" frictionloss="0"/>
      <geom contype="1" conaffinity="0" condim="3" friction="0.8 0.02 0.01"/>
      <motor ctrllimited="true"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="1" condim="3" friction="0.8 0.02 0.01"/>
    <body name="trunk" pos="0 0 0.30" childclass="go1">
      <freejoint name="root"/>
      <inertial pos="0.0223 0.002 -0.0005" quat="-0.00342088 0.705204 0.000106698 0.708996" mass="5.204" diaginertia="0.0716565 0.0630105 0.0168101"/>
      <geom name="trunk_box" type="box" size="0.1881 0.04675 0.057" rgba="0.3 0.3 0.35 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>

      <body name="FR_hip" pos="0.1881 -0.04675 0">
        <inertial pos="-0.0049166 0.00762615 -8.865e-05" quat="0.507341 0.514169 0.495027 0.482891" mass="0.68" diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FR_hip_joint" type="hinge" axis="1 0 0" range="-0.863 0.863"/>
        <geom name="FR_hip_geom" type="cylinder" size="0.046 0.02" quat="1 1 0 0" contype="0" rgba="0.5 0.5 0.5 1"/>
        <body name="FR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009" diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FR_thigh_joint" type="hinge" axis="0 1 0" range="-0.686 4.501"/>
          <geom name="FR_thigh_geom" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2" rgba="0.6 0.6 0.6 1"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592" mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FR_calf_joint" type="hinge" axis="0 1 0" range="-2.818 -0.888"/>
            <geom name="FR_calf_geom" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.19" rgba="0.6 0.6 0.6 1"/>
            <geom name="FR_foot" type="sphere" size="0.02" pos="0 0 -0.213" rgba="0.1 0.1 0.1 1"/>
            <site name="FR_foot" pos="0 0 -0.213" size="0.02"/>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.1881 0.04675 0">
        <inertial pos="-0.0049166 -0.00762615 -8.865e-05" quat="0.482891 0.495027 0.514169 0.507341" mass="0.68" diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FL_hip_joint" type="hinge" axis="1 0 0" range="-0.863 0.863"/>
        <geom name="FL_hip_geom" type="cylinder" size="0.046 0.02" quat="1 1 0 0" contype="0" rgba="0.5 0.5 0.5 1"/>
        <body name="FL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009" diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FL_thigh_joint" type="hinge" axis="0 1 0" range="-0.686 4.501"/>
          <geom name="FL_thigh_geom" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2" rgba="0.6 0.6 0.6 1"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592" mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FL_calf_joint" type="hinge" axis="0 1 0" range="-2.818 -0.888"/>
            <geom name="FL_calf_geom" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.19" rgba="0.6 0.6 0.6 1"/>
            <geom name="FL_foot" type="sphere" size="0.02" pos="0 0 -0.213" rgba="0.1 0.1 0.1 1"/>
            <site name="FL_foot" pos="0 0 -0.213" size="0.02"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1881 -0.04675 0">
        <inertial pos="0.0049166 0.00762615 -8.865e-05" quat="0.495027 0.482891 0.507341 0.514169" mass="0.68" diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RR_hip_joint" type="hinge" axis="1 0 0" range="-0.863 0.863"/>
        <geom name="RR_hip_geom" type="cylinder" size="0.046 0.02" quat="1 1 0 0" contype="0" rgba="0.5 0.5 0.5 1"/>
        <body name="RR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009" diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RR_thigh_joint" type="hinge" axis="0 1 0" range="-0.686 4.501"/>
          <geom name="RR_thigh_geom" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2" rgba="0.6 0.6 0.6 1"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592" mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RR_calf_joint" type="hinge" axis="0 1 0" range="-2.818 -0.888"/>
            <geom name="RR_calf_geom" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.19" rgba="0.6 0.6 0.6 1"/>
            <geom name="RR_foot" type="sphere" size="0.02" pos="0 0 -0.213" rgba="0.1 0.1 0.1 1"/>
            <site name="RR_foot" pos="0 0 -0.213" size="0.02"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1881 0.04675 0">
        <inertial pos="0.0049166 -0.00762615 -8.865e-05" quat="0.514169 0.507341 0.482891 0.495027" mass="0.68" diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RL_hip_joint" type="hinge" axis="1 0 0" range="-0.863 0.863"/>
        <geom name="RL_hip_geom" type="cylinder" size="0.046 0.02" quat="1 1 0 0" contype="0" rgba="0.5 0.5 0.5 1"/>
        <body name="RL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009" diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RL_thigh_joint" type="hinge" axis="0 1 0" range="-0.686 4.501"/>
          <geom name="RL_thigh_geom" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2" rgba="0.6 0.6 0.6 1"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592" mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RL_calf_joint" type="hinge" axis="0 1 0" range="-2.818 -0.888"/>
            <geom name="RL_calf_geom" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.19" rgba="0.6 0.6 0.6 1"/>
            <geom name="RL_foot" type="sphere" size="0.02" pos="0 0 -0.213" rgba="0.1 0.1 0.1 1"/>
            <site name="RL_foot" pos="0 0 -0.213" size="0.02"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="FR_hip" joint="FR_hip_joint" ctrlrange="-23.7 23.7"/>
    <motor name="FR_thigh" joint="FR_thigh_joint" ctrlrange="-23.7 23.7"/>
    <motor name="FR_calf" joint="FR_calf_joint" ctrlrange="-35.55 35.55"/>
    <motor name="FL_hip" joint="FL_hip_joint" ctrlrange="-23.7 23.7"/>
    <motor name="FL_thigh" joint="FL_thigh_joint" ctrlrange="-23.7 23.7"/>
    <motor name="FL_calf" joint="FL_calf_joint" ctrlrange="-35.55 35.55"/>
    <motor name="RR_hip" joint="RR_hip_joint" ctrlrange="-23.7 23.7"/>
    <motor name="RR_thigh" joint="RR_thigh_joint" ctrlrange="-23.7 23.7"/>
    <motor name="RR_calf" joint="RR_calf_joint" ctrlrange="-35.55 35.55"/>
    <motor name="RL_hip" joint="RL_hip_joint" ctrlrange="-23.7 23.7"/>
    <motor name="RL_thigh" joint="RL_thigh_joint" ctrlrange="-23.7 23.7"/>
    <motor name="RL_calf" joint="RL_calf_joint" ctrlrange="-35.55 35.55"/>
  </actuator>

  <sensor>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_acc" site="imu"/>
  </sensor>

  <keyframe>
    <key name="stand" qpos="0 0 0.30 1 0 0 0  0 0.8 -1.6  0 0.8 -1.6  0 0.8 -1.6  0 0.8 -1.6"/>
  </keyframe>
</mujoco>
