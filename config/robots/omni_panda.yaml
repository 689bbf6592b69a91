# omni_panda: an omnidirectional (mecanum) base carrying a Franka Emika Panda.
# The URDF (ours, the Panda part Apache-2.0 from franka_description): omni_panda.urdf.
# [S] from the Panda URDF, [P] proposed.
name: omni_panda
description: 'omnidirectional base + Franka Emika Panda (7 DoF)'
urdf: omni_panda.urdf
base_link: base_link          # on the ground under the base centre
ee_link: panda_hand_tcp       # between the fingertips, 0.1034 m beyond the hand flange
base:
  type: omnidirectional
  max_speed_mps: 0.8          # [P] soft bound on |xdot|, |ydot|
  max_yaw_rate_rad_s: 1.0     # [P]
  footprint_m: [0.8, 0.6]     # [P] wheel contact rectangle
home:                         # [S] the Panda's usual ready pose
  panda_joint2: -0.785
  panda_joint4: -2.356
  panda_joint6: 1.571
  panda_joint7: 0.785
planner:
  R_base: [1.0, 1.0, 1.0]     # [P]
  R_joints: [0.1]             # [P]
  Qf_base: [3.0, 3.0, 3.0]    # [P]
  Qf_joints: [0.0]            # [P]
  ee_hold_gain: 2.0           # [P] 1/s
  horizon_s: 15.0             # [P]
  docking_weight: 3.0         # [P] 1/m
