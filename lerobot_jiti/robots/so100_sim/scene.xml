<!--
  so100_sim: an SO-100-like 5-DoF arm with a one-jaw gripper on a table, a red cube and a green target pad.
  Authored for lerobot-jiti from MuJoCo primitives only (no meshes; Apache-2.0 with the project). Link lengths
  and joint ranges follow the SO-ARM100 (TheRobotStudio) layout: base pan, shoulder lift, elbow flex, wrist
  flex, wrist roll, gripper. Joint zero = the middle of each joint's range (LeRobot's calibrated zero).
-->
<mujoco model="so100_sim">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81" cone="elliptic" impratio="10"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
  </visual>
  <asset>
    <texture name="wood" type="2d" builtin="checker" rgb1="0.72 0.60 0.45" rgb2="0.68 0.56 0.42" width="256" height="256"/>
    <material name="table" texture="wood" texrepeat="6 6" reflectance="0.05"/>
    <material name="arm" rgba="0.95 0.95 0.93 1"/>
    <material name="motor" rgba="0.12 0.12 0.14 1"/>
    <material name="jaw" rgba="0.25 0.25 0.28 1"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.85 0.88 0.92" rgb2="0.55 0.6 0.68" width="64" height="64"/>
  </asset>
  <default>
    <joint damping="0.6" armature="0.01"/>
    <geom friction="1.2 0.02 0.002" solref="0.005 1"/>
    <position forcelimited="true"/>
  </default>
  <worldbody>
    <light pos="0.3 0.3 1.2" dir="-0.2 -0.2 -1" diffuse="0.6 0.6 0.6" castshadow="true"/>
    <geom name="table" type="box" size="0.45 0.4 0.02" pos="0.2 0 -0.02" material="table"/>
    <geom name="target" type="box" size="0.035 0.035 0.0015" pos="0.2 -0.12 0.0015" rgba="0.2 0.7 0.3 1"
          contype="0" conaffinity="0"/>
    <body name="cube" pos="0.2 0.12 0.015">
      <freejoint name="cube"/>
      <geom name="cube" type="box" size="0.014 0.014 0.014" rgba="0.85 0.18 0.15 1" mass="0.03"/>
    </body>
    <camera name="front" pos="0.62 0 0.32" xyaxes="0 1 0 -0.45 0 0.9" fovy="55"/>
    <camera name="top" pos="0.2 0 0.75" xyaxes="0 -1 0 1 0 0" fovy="50"/>
    <body name="base" pos="0 0 0">
      <geom type="cylinder" size="0.045 0.022" pos="0 0 0.022" material="arm"/>
      <body name="shoulder" pos="0 0 0.044">
        <joint name="shoulder_pan" axis="0 0 1" range="-1.92 1.92"/>
        <geom type="box" size="0.024 0.032 0.03" pos="0 0 0.03" material="motor"/>
        <body name="upper_arm" pos="0 0 0.06">
          <joint name="shoulder_lift" axis="0 1 0" range="-1.75 1.75"/>
          <geom type="capsule" fromto="0 0 0 0 0 0.112" size="0.017" material="arm"/>
          <body name="forearm" pos="0 0 0.112">
            <joint name="elbow_flex" axis="0 1 0" range="-1.69 1.69"/>
            <geom type="box" size="0.016 0.02 0.016" material="motor"/>
            <geom type="capsule" fromto="0 0 0 0.135 0 0" size="0.015" material="arm"/>
            <body name="wrist" pos="0.135 0 0">
              <joint name="wrist_flex" axis="0 1 0" range="-1.66 1.66"/>
              <geom type="box" size="0.015 0.02 0.015" material="motor"/>
              <geom type="capsule" fromto="0 0 0 0.045 0 0" size="0.013" material="arm"/>
              <body name="hand" pos="0.045 0 0">
                <joint name="wrist_roll" axis="1 0 0" range="-2.74 2.84"/>
                <geom name="palm" type="box" size="0.012 0.026 0.012" material="motor"/>
                <camera name="wrist" pos="-0.005 0 0.03" xyaxes="0 -1 0 0.3 0 0.95" fovy="80"/>
                <geom name="fixed_jaw" type="box" size="0.032 0.004 0.009" pos="0.042 0.018 0" material="jaw"/>
                <body name="moving_jaw" pos="0.012 -0.018 0">
                  <joint name="gripper" axis="0 0 -1" range="-0.17 1.75"/>
                  <geom name="moving_jaw" type="box" size="0.032 0.004 0.009" pos="0.03 0 0" material="jaw"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="shoulder_pan" joint="shoulder_pan" kp="40" kv="2" forcerange="-6 6"/>
    <position name="shoulder_lift" joint="shoulder_lift" kp="60" kv="3" forcerange="-8 8"/>
    <position name="elbow_flex" joint="elbow_flex" kp="40" kv="2" forcerange="-6 6"/>
    <position name="wrist_flex" joint="wrist_flex" kp="15" kv="0.8" forcerange="-3 3"/>
    <position name="wrist_roll" joint="wrist_roll" kp="8" kv="0.4" forcerange="-2 2"/>
    <position name="gripper" joint="gripper" kp="6" kv="0.3" forcerange="-1.2 1.2"/>
  </actuator>
</mujoco>
