<!--
  D'Manus (ROBEL) three-finger hand on TCDM's 6-dof wrist mount, written for task-compiler.

  Kinematics (body offsets, orientations, joint axes and ranges) are facts taken from the
  ROBEL D'Manus model as shipped by TCDM (tcdm/envs/assets/robots/dmanus/base.xml, Apache-2.0,
  Vikash Kumar; extracted by Sudeep Dasari). Geometry is ours: boxes sized to the bounding
  boxes of ROBEL's convex collision meshes, so no mesh is needed. See README.md.
-->
<mujoco model="dmanus">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="dmanus">
      <joint armature="0.001" damping="1" limited="true"/>
      <position ctrllimited="true" kp="10"/>
      <default class="visual">
        <geom type="box" contype="0" conaffinity="0" group="2" rgba="0.22 0.22 0.24 1" mass="0"/>
      </default>
      <default class="collision">
        <geom type="box" contype="1" conaffinity="0" condim="4" group="2" margin="0.0005" rgba="0.25 0.25 0.28 1" density="1000"/>
      </default>
      <default class="keypoint">
        <site type="sphere" size="0.006" group="4" rgba="1 0.3 0.3 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="mount" pos="0 -0.7 0.2" euler="-1.57 0 3.14">
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.005 0.005 0.005"/>
      <joint name="ARTx" type="slide" axis="1 0 0" range="-0.25 0.25" damping="20"/>
      <joint name="ARTy" type="slide" axis="0 1 0" range="-0.2 0.1" damping="20"/>
      <joint name="ARTz" type="slide" axis="0 0 1" range="-0.1 0.7" damping="20"/>
      <joint name="ARRx" type="hinge" axis="1 0 0" range="-1.75 1.75" damping="20"/>
      <joint name="ARRy" type="hinge" axis="0 1 0" range="-1.75 1.75" damping="20"/>
      <joint name="ARRz" type="hinge" axis="0 0 1" range="-2.5 2.5" damping="20"/>
      <body name="palm" pos="0 0 0.09125" childclass="dmanus">
        <site name="wrist" class="keypoint"/>
        <geom name="palm_center" class="collision" pos="-0.001 0 0.0501" size="0.018 0.0255 0.0531"/>
        <geom name="palm_left" class="collision" pos="0.0387 0 0.05975" size="0.0217 0.0255 0.05655"/>
        <geom name="palm_right" class="collision" pos="-0.0408 0 0.05975" size="0.0218 0.0255 0.05655"/>
        <geom name="palm_thumb" class="collision" pos="0.0567 0 0.02415" size="0.0147 0.0255 0.02555"/>
        <geom class="visual" pos="0 0 0.0551" size="0.061 0.026 0.0581" rgba="0.85 0.85 0.85 1"/>

        <!-- thumb: TFJ1 (abduction), TFJ2, TFJ2e, TFJ3 -->
        <body name="thumb_base" pos="0.0343 0.0015 0.027" euler="0 1.92 0">
          <body name="thumb_proximal" pos="0 0 0.03475">
            <joint name="TFJ1" axis="0 1 0" range="-0.75 0.57"/>
            <site name="th_knuckle" class="keypoint"/>
            <geom name="th_proximal_a" class="collision" pos="0 -0.0034 0.0125" size="0.012 0.023875 0.015"/>
            <geom name="th_proximal_b" class="collision" pos="0 -0.0045 0.0418" size="0.02325 0.01425 0.017" euler="1.57 1.57 0"/>
            <body name="thumb_middle" pos="-0.001 -0.0165 0.042">
              <joint name="TFJ2" axis="1 0 0" range="0 1.89"/>
              <geom name="th_middle_a" class="collision" pos="0 0 0.0275" size="0.021 0.0123 0.0275" euler="0.114 0 0"/>
              <geom name="th_middle_b" class="collision" pos="0 0 0.078" size="0.01425 0.017 0.02325" euler="0 0 1.57"/>
              <body name="thumb_middle_extra" pos="0 0 0.09025">
                <joint name="TFJ2e" axis="1 0 0" range="0 1.4"/>
                <site name="th_middle" class="keypoint"/>
                <geom name="th_middle2_a" class="collision" pos="0 0 0.0275" size="0.021 0.0123 0.0275" euler="0.114 0 0"/>
                <geom name="th_middle2_b" class="collision" pos="0 0 0.078" size="0.01425 0.017 0.02325" euler="0 0 1.57"/>
                <body name="thumb_distal" pos="0 0 0.09025">
                  <joint name="TFJ3" axis="1 0 0" range="0 1.57"/>
                  <site name="th_distal" class="keypoint"/>
                  <geom name="th_distal_link" class="collision" pos="0 0 0.014" size="0.0205 0.012 0.014"/>
                  <geom name="th_tip" class="collision" pos="0 -0.00105 0.07035" size="0.0205 0.01305 0.04385"/>
                  <site name="th_tip" class="keypoint" pos="0 0 0.075"/>
                </body>
              </body>
            </body>
          </body>
        </body>

        <!-- index finger: IFJ1 (abduction), IFJ2, IFJ3 -->
        <body name="index_base" pos="0.0445 0.002 0.06325">
          <body name="index_proximal" pos="0 0 0.03475">
            <joint name="IFJ1" axis="0 1 0" range="-0.436 0.436"/>
            <site name="ff_knuckle" class="keypoint" pos="0 0 0.03"/>
            <geom name="ff_proximal_a" class="collision" pos="0 0 0.01308" size="0.012 0.0205 0.015"/>
            <geom name="ff_proximal_b" class="collision" pos="0 -0.0045 0.0418" size="0.02325 0.01425 0.017" euler="1.57 1.57 0"/>
            <body name="index_middle" pos="-0.001 -0.0165 0.042">
              <joint name="IFJ2" axis="1 0 0" range="0 1.71"/>
              <site name="ff_middle" class="keypoint" pos="0 0 0.075"/>
              <geom name="ff_middle_a" class="collision" pos="0 0 0.0275" size="0.021 0.0123 0.0275" euler="0.114 0 0"/>
              <geom name="ff_middle_b" class="collision" pos="0 0 0.078" size="0.01425 0.017 0.02325" euler="0 0 1.57"/>
              <body name="index_distal" pos="0 0 0.09025">
                <joint name="IFJ3" axis="1 0 0" range="0 1.52"/>
                <site name="ff_distal" class="keypoint"/>
                <geom name="ff_distal_link" class="collision" pos="0 0 0.014" size="0.0205 0.012 0.014"/>
                <geom name="ff_tip" class="collision" pos="0 -0.00105 0.07035" size="0.0205 0.01305 0.04385"/>
                <site name="ff_tip" class="keypoint" pos="0 0 0.075"/>
              </body>
            </body>
          </body>
        </body>

        <!-- second finger (ROBEL's "little" finger, TCDM's "rf"): LFJ1 (abduction), LFJ2, LFJ3 -->
        <body name="little_base" pos="-0.0445 0.002 0.06325">
          <body name="little_proximal" pos="0 0 0.03475">
            <joint name="LFJ1" axis="0 1 0" range="-0.52 0.35"/>
            <site name="rf_knuckle" class="keypoint" pos="0 0 0.03"/>
            <geom name="rf_proximal_a" class="collision" pos="0 0 0.0125" size="0.012 0.0205 0.015"/>
            <geom name="rf_proximal_b" class="collision" pos="0 -0.0045 0.0418" size="0.02325 0.01425 0.017" euler="1.57 1.57 0"/>
            <body name="little_middle" pos="-0.001 -0.0165 0.042">
              <joint name="LFJ2" axis="1 0 0" range="0 1.54"/>
              <site name="rf_middle" class="keypoint" pos="0 0 0.075"/>
              <geom name="rf_middle_a" class="collision" pos="0 0 0.0275" size="0.021 0.0123 0.0275" euler="0.114 0 0"/>
              <geom name="rf_middle_b" class="collision" pos="0 0 0.078" size="0.01425 0.017 0.02325" euler="0 0 1.57"/>
              <body name="little_distal" pos="0 0 0.09025">
                <joint name="LFJ3" axis="1 0 0" range="0 1.48"/>
                <site name="rf_distal" class="keypoint"/>
                <geom name="rf_distal_link" class="collision" pos="0 0 0.014" size="0.0205 0.012 0.014"/>
                <geom name="rf_tip" class="collision" pos="0 -0.00105 0.07035" size="0.0205 0.01305 0.04385"/>
                <site name="rf_tip" class="keypoint" pos="0 0 0.075"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- finger-finger and fingertip-palm pairs, as ROBEL's model -->
    <pair geom1="th_middle_a" geom2="ff_proximal_a" condim="1"/>
    <pair geom1="th_middle_b" geom2="ff_proximal_b" condim="1"/>
    <pair geom1="th_middle2_a" geom2="ff_middle_a" condim="1"/>
    <pair geom1="th_middle2_b" geom2="ff_middle_b" condim="1"/>
    <pair geom1="th_distal_link" geom2="ff_distal_link" condim="1"/>
    <pair geom1="th_tip" geom2="ff_tip" condim="1"/>
    <pair geom1="th_middle_a" geom2="rf_proximal_a" condim="1"/>
    <pair geom1="th_middle_b" geom2="rf_proximal_b" condim="1"/>
    <pair geom1="th_middle2_a" geom2="rf_middle_a" condim="1"/>
    <pair geom1="th_middle2_b" geom2="rf_middle_b" condim="1"/>
    <pair geom1="th_tip" geom2="rf_tip" condim="1"/>
    <pair geom1="ff_proximal_a" geom2="rf_proximal_a" condim="1"/>
    <pair geom1="ff_proximal_b" geom2="rf_proximal_b" condim="1"/>
    <pair geom1="ff_middle_a" geom2="rf_middle_a" condim="1"/>
    <pair geom1="ff_middle_b" geom2="rf_middle_b" condim="1"/>
    <pair geom1="ff_tip" geom2="rf_tip" condim="1"/>
    <pair geom1="palm_center" geom2="ff_tip" condim="1"/>
    <pair geom1="palm_center" geom2="rf_tip" condim="1"/>
    <pair geom1="palm_center" geom2="th_tip" condim="1"/>
  </contact>

  <actuator>
    <!-- gains from TCDM robots/dmanus/actuators.xml; ctrlrange = joint range, but ARTz: TCDM's -0.3
         below (past the joint's -0.1, as TCDM aims it) and the joint's 0.7 above (TCDM's 0.5
         cannot hold the pre-grasps at 0.55-0.70 that objects lower than TCDM's need) -->
    <position name="A_ARTx" joint="ARTx" kp="50" ctrlrange="-0.25 0.25"/>
    <position name="A_ARTy" joint="ARTy" kp="50" ctrlrange="-0.2 0.1"/>
    <position name="A_ARTz" joint="ARTz" kp="50" ctrlrange="-0.3 0.7"/>
    <position name="A_ARRx" joint="ARRx" kp="25" ctrlrange="-1.75 1.75"/>
    <position name="A_ARRy" joint="ARRy" kp="25" ctrlrange="-1.75 1.75"/>
    <position name="A_ARRz" joint="ARRz" kp="25" ctrlrange="-2.5 2.5"/>
    <position name="A_TFJ1" joint="TFJ1" class="dmanus" ctrlrange="-0.75 0.57"/>
    <position name="A_TFJ2" joint="TFJ2" class="dmanus" ctrlrange="0 1.89"/>
    <position name="A_TFJ2e" joint="TFJ2e" class="dmanus" ctrlrange="0 1.4"/>
    <position name="A_TFJ3" joint="TFJ3" class="dmanus" ctrlrange="0 1.57"/>
    <position name="A_IFJ1" joint="IFJ1" class="dmanus" ctrlrange="-0.436 0.436"/>
    <position name="A_IFJ2" joint="IFJ2" class="dmanus" ctrlrange="0 1.71"/>
    <position name="A_IFJ3" joint="IFJ3" class="dmanus" ctrlrange="0 1.52"/>
    <position name="A_LFJ1" joint="LFJ1" class="dmanus" ctrlrange="-0.52 0.35"/>
    <position name="A_LFJ2" joint="LFJ2" class="dmanus" ctrlrange="0 1.54"/>
    <position name="A_LFJ3" joint="LFJ3" class="dmanus" ctrlrange="0 1.48"/>
  </actuator>
</mujoco>
