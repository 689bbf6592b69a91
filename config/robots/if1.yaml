# IF1 (In Situ Fabricator 1): tracked base + ABB IRB 4600-40/2.55 (paper Sec. IV-A).
# The URDF is written by slq_mpc.models.if1_urdf from config/if1.yaml (a test keeps the two
# in step); provenance of the values ([S] published, [C] computed, [P] proposed):
# config/if1.yaml and docs/models.md.
name: if1
description: 'IF1: tracked base + ABB IRB 4600-40/2.55'
urdf: if1.urdf
base_link: base_link          # ground point under the geometric centre of the tracks
ee_link: tool0                # flange origin, tool z out of the flange
base:
  type: differential
  half_gauge_m: 0.475         # [P] b, gauge 0.95 m
  cor_offset_m: 0.0           # [P] d
  max_wheel_speed_mps: 0.5    # [P] track speed limit
  max_speed_mps: 0.5          # [P] soft bound on |xdot|, |ydot|
  max_yaw_rate_rad_s: 0.6     # [P]
  footprint_m: [1.35, 1.2]    # [P] track contact length x (2 b + shoe width)
  drive_joints: [track_left, track_right]   # track encoders in joint_states [m/s]
home:                         # [P] the start posture of experiments A-C
  joint_2: 0.3
  joint_3: -0.3
  joint_5: 0.8
planner:
  R_base: [1.0, 1.0, 1.0]     # [S] paper footnote 3
  R_joints: [0.1]             # [S]
  Qf_base: [3.0, 3.0, 3.0]    # [S]
  Qf_joints: [0.0]            # [S]
  ee_hold_gain: 2.0           # [P] 1/s
  limit_weight: 100.0         # [P]
  horizon_s: 15.0             # [S]
  docking_weight: 3.0         # [P] 1/m
  docking_eps_m: 0.01         # [P] m
