# PAL Robotics TIAGo (no hand): differential PMB2 base, torso lift + 7-DoF arm.
# The URDF is the one of the example-robot-data package (pip install 'slq_mpc[robots]');
# its license and why it is not copied here: docs/models.md. [C] computed from that URDF,
# [P] proposed.
name: tiago
description: 'PAL Robotics TIAGo: differential base, torso lift, 7-DoF arm'
urdf: package://example-robot-data/robots/tiago_description/robots/tiago_no_hand.urdf
base_link: base_footprint     # on the ground under the wheel axle centre
ee_link: arm_tool_link        # arm flange
base:
  type: differential
  half_gauge_m: 0.2022        # [C] wheel joints at y = +-0.2022 m
  cor_offset_m: 0.0           # [C] base_footprint lies on the wheel axle
  max_wheel_speed_mps: 1.0    # [C] wheel joint limit 10.15 rad/s x radius 0.0985 m
  max_speed_mps: 1.0          # [P] soft bound on |xdot|, |ydot|
  max_yaw_rate_rad_s: 1.0     # [P]
  footprint_m: [0.54, 0.54]   # [P] base diameter
  drive_joints: [wheel_left_joint, wheel_right_joint]   # wheel surface speeds [m/s]
home:                         # [P] arm raised in front of the robot, elbow bent
  torso_lift_joint: 0.15
  arm_1_joint: 0.8
  arm_2_joint: 0.3
  arm_3_joint: -1.0
  arm_4_joint: 1.5
  arm_5_joint: -1.2
  arm_6_joint: 0.6
  arm_7_joint: 0.0
planner:
  R_base: [1.0, 1.0, 1.0]     # [P] the IF1 weights
  R_joints: [0.1]             # [P]
  Qf_base: [3.0, 3.0, 3.0]    # [P]
  Qf_joints: [0.0]            # [P]
  ee_hold_gain: 2.0           # [P] 1/s
  horizon_s: 15.0             # [P]
  docking_weight: 3.0         # [P] 1/m
