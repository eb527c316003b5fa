<?xml version="1.0"?>
<!--
  PUMA 560 of puma-rt for the Foxglove 3D panel (see foxglove/README.md).

  Kinematics: the standard DH table of shared/src/params.rs (Corke's Robotics Toolbox Puma560),
  split as `kinematics::urdf_chain` does, so that these links are exactly the frames of `/tf`:
    world -> base_link            identity (fixed)
    base_link -> link1            Rz(q1)
    link(i-1) -> link(i), i=2..6  Tz(d_(i-1)) Tx(a_(i-1)) Rx(alpha_(i-1)) Rz(q_i)
                                  (origin xyz = (a, 0, d), rpy = (alpha, 0, 0) of DH row i-1)
    link6 -> flange               Tz(d6) Tx(a6) Rx(alpha6) (fixed; identity for this arm)
  DH frame {i} of the table is therefore fixed in URDF link i, at the origin of the joint that
  follows it. shared/tests/urdf.rs checks every number of this file against the Rust model.

  Geometry: primitives only, sized from the DH table (d1 = 0.67183, a2 = 0.4318, d3 = 0.15005,
  a3 = 0.0203, d4 = 0.4318); the widths and the 0.245 m lateral offset of the upper arm are
  illustrative (the upper arm's centre of mass lies 0.2275 m along the shoulder axis).
  Limits: position from qlim; velocity = V_max / (|G| Ke) (no-load speed) and
  effort = |G| Km V_max / Ra (stall torque) of the model's motors at V_max = 40 V, rounded.
  Inertials: mass, centre of mass and inertia of params.rs, expressed in DH frame {i}
  (link1 has no mass in the model and no inertial here).
-->
<robot name="puma560">
  <material name="pedestal_grey">
    <color rgba="0.55 0.56 0.58 1"/>
  </material>
  <material name="puma_orange">
    <color rgba="0.95 0.50 0.12 1"/>
  </material>
  <material name="wrist_dark">
    <color rgba="0.22 0.23 0.25 1"/>
  </material>
  <material name="flange_silver">
    <color rgba="0.82 0.83 0.85 1"/>
  </material>
  <material name="marker_red">
    <color rgba="0.85 0.10 0.10 1"/>
  </material>

  <link name="world"/>

  <joint name="world_to_base" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Static pedestal: floor plate and column, from the floor (base origin) up to the turntable. -->
  <link name="base_link">
    <visual name="base_plate">
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.18" length="0.03"/>
      </geometry>
      <material name="pedestal_grey"/>
    </visual>
    <visual name="column">
      <origin xyz="0 0 0.295" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.1" length="0.53"/>
      </geometry>
      <material name="pedestal_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803190927" upper="2.792526803190927" effort="270" velocity="2.8"/>
  </joint>

  <!-- Trunk top, turning with q1 (origin on the floor, z up): the vertical housing around the
       shoulder height d1 and the shoulder boss along the joint-2 axis, which is -y here
       (joint2 rpy = (pi/2, 0, 0)), reaching out to the upper arm. -->
  <link name="link1">
    <visual name="trunk">
      <origin xyz="0 0 0.66" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.1" length="0.2"/>
      </geometry>
      <material name="puma_orange"/>
    </visual>
    <visual name="shoulder_boss">
      <origin xyz="0 -0.085 0.67183" rpy="1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.08" length="0.17"/>
      </geometry>
      <material name="puma_orange"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.67183" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7853981633974483" upper="3.9269908169872414" effort="468" velocity="1.6"/>
  </joint>

  <!-- Upper arm (origin on the shoulder axis z, x towards the elbow): a hub on the shoulder axis
       and a beam along x over a2 = 0.4318 to the elbow (the next joint's origin is (a2, 0, 0)),
       offset 0.245 m along the shoulder axis so that the forearm (plane z = d3) clears it. -->
  <link name="link2">
    <inertial>
      <origin xyz="0.068 0.006 0.2275" rpy="0 0 0"/>
      <mass value="17.4"/>
      <inertia ixx="0.13" ixy="0" ixz="0" iyy="0.524" iyz="0" izz="0.539"/>
    </inertial>
    <visual name="shoulder_hub">
      <origin xyz="0 0 0.225" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.09" length="0.11"/>
      </geometry>
      <material name="puma_orange"/>
    </visual>
    <visual name="upper_arm">
      <origin xyz="0.2159 0 0.245" rpy="0 0 0"/>
      <geometry>
        <box size="0.4318 0.12 0.08"/>
      </geometry>
      <material name="puma_orange"/>
    </visual>
    <visual name="elbow_boss">
      <origin xyz="0.4318 0 0.245" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.065" length="0.08"/>
      </geometry>
      <material name="puma_orange"/>
    </visual>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4318 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.9269908169872414" upper="0.7853981633974483" effort="244" velocity="3.1"/>
  </joint>

  <!-- Forearm (origin on the elbow axis z): the elbow hub around the forearm plane z = d3, and the
       forearm along the joint-4 axis, which is +y here (joint4 rpy = (-pi/2, 0, 0)), from the
       joint-4 origin (a3, 0, d3) towards the wrist centre (a3, d4, d3); it extends 0.09 m behind
       the elbow and stops 0.075 m short of the wrist centre, where the wrist housing starts. -->
  <link name="link3">
    <inertial>
      <origin xyz="0 0.07 0.16415" rpy="-1.5707963267948966 0 0"/>
      <mass value="4.8"/>
      <inertia ixx="0.066" ixy="0" ixz="0" iyy="0.086" iyz="0" izz="0.0125"/>
    </inertial>
    <visual name="elbow_hub">
      <origin xyz="0 0 0.155" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.1"/>
      </geometry>
      <material name="puma_orange"/>
    </visual>
    <visual name="forearm">
      <origin xyz="0.0203 0.1334 0.15005" rpy="-1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.045" length="0.4468"/>
      </geometry>
      <material name="puma_orange"/>
    </visual>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0203 0 0.15005" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.9198621771937625" upper="2.9670597283903604" effort="32.6" velocity="7.3"/>
  </joint>

  <!-- Wrist roll (origin at the joint-4 origin, z along the forearm): the housing at the end of the
       forearm and a yoke whose two arms (at y = +-0.042) hold the joint-5 axis (-y here) at the wrist
       centre (0, 0, d4). -->
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.4508" rpy="1.5707963267948966 0 0"/>
      <mass value="0.82"/>
      <inertia ixx="0.0018" ixy="0" ixz="0" iyy="0.0013" iyz="0" izz="0.0018"/>
    </inertial>
    <visual name="wrist_housing">
      <origin xyz="0 0 0.3718" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.045" length="0.03"/>
      </geometry>
      <material name="wrist_dark"/>
    </visual>
    <visual name="yoke_left">
      <origin xyz="0 0.042 0.4168" rpy="0 0 0"/>
      <geometry>
        <box size="0.04 0.012 0.06"/>
      </geometry>
      <material name="wrist_dark"/>
    </visual>
    <visual name="yoke_right">
      <origin xyz="0 -0.042 0.4168" rpy="0 0 0"/>
      <geometry>
        <box size="0.04 0.012 0.06"/>
      </geometry>
      <material name="wrist_dark"/>
    </visual>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.4318" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7453292519943295" upper="1.7453292519943295" effort="33.9" velocity="7.0"/>
  </joint>

  <!-- Wrist pitch (origin at the wrist centre, z = joint-5 axis): the pin between the yoke arms and a
       stub along the joint-6 axis, which is +y here (joint6 rpy = (-pi/2, 0, 0)). -->
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <mass value="0.34"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0003"/>
    </inertial>
    <visual name="wrist_pin">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.03" length="0.07"/>
      </geometry>
      <material name="wrist_dark"/>
    </visual>
    <visual name="tool_stub">
      <origin xyz="0 0.02 0" rpy="-1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.022" length="0.04"/>
      </geometry>
      <material name="wrist_dark"/>
    </visual>
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.642575810304916" upper="4.642575810304916" effort="27.9" velocity="8.5"/>
  </joint>

  <!-- Tool roll (origin at the wrist centre, z = tool axis): the flange shaft. -->
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.032" rpy="0 0 0"/>
      <mass value="0.09"/>
      <inertia ixx="0.00015" ixy="0" ixz="0" iyy="0.00015" iyz="0" izz="0.00004"/>
    </inertial>
    <visual name="flange_shaft">
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.028" length="0.01"/>
      </geometry>
      <material name="flange_silver"/>
    </visual>
  </link>

  <joint name="flange_joint" type="fixed">
    <parent link="link6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Flange frame = DH frame {6} (d6 = 0: at the wrist centre). The disc is drawn 0.05 m out along
       the tool axis so it is visible outside the wrist, with a red key on +x that shows q6. -->
  <link name="flange">
    <visual name="flange_disc">
      <origin xyz="0 0 0.054" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.04" length="0.008"/>
      </geometry>
      <material name="flange_silver"/>
    </visual>
    <visual name="flange_key">
      <origin xyz="0.03 0 0.06" rpy="0 0 0"/>
      <geometry>
        <box size="0.016 0.008 0.006"/>
      </geometry>
      <material name="marker_red"/>
    </visual>
  </link>
</robot>
