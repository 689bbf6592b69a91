# IF1 model: tracked base + ABB IRB 4600-40/2.55 (plain YAML, read by slq_mpc.models.if1).
# Provenance of every value: [S] published (source in docs/models.md), [C] computed from [S]
# values, [P] proposed (no public figure; a parameter to tune).
# Units: m, rad (angles below are given in deg where marked *_deg and converted on load), s.

arm:
  # ROS-Industrial abb_irb4600_support (40/2.55), limits/speeds from ABB 3HAC032885-001 [S]
  joints:
    - {name: joint_1, origin_xyz: [0.0, 0.0, 0.495], axis: z,
       lower_deg: -180.0, upper_deg: 180.0, speed_deg_s: 175.0}   # [S]
    - {name: joint_2, origin_xyz: [0.175, 0.0, 0.0], axis: y,
       lower_deg: -90.0, upper_deg: 150.0, speed_deg_s: 175.0}    # [S]
    - {name: joint_3, origin_xyz: [0.0, 0.0, 1.095], axis: y,
       lower_deg: -180.0, upper_deg: 75.0, speed_deg_s: 175.0}    # [S]
    - {name: joint_4, origin_xyz: [0.0, 0.0, 0.175], axis: x,
       lower_deg: -400.0, upper_deg: 400.0, speed_deg_s: 250.0}   # [S]
    - {name: joint_5, origin_xyz: [1.270, 0.0, 0.0], axis: y,
       lower_deg: -125.0, upper_deg: 120.0, speed_deg_s: 250.0}   # [S]
    - {name: joint_6, origin_xyz: [0.135, 0.0, 0.0], axis: x,
       lower_deg: -400.0, upper_deg: 400.0, speed_deg_s: 360.0}   # [S]
  # tool0 = flange (link_6) rotated +90 deg about y: tool z points out of the flange [S]
  tool0_rpy: [0.0, 1.5707963267948966, 0.0]
  mass_kg: 440.0            # [C] from the 4.35 kN static foundation load

base:
  half_gauge_b: 0.475       # [P] half the track gauge (gauge 0.95 m), eq. (10)
  cor_offset_d: 0.0         # [P] CoR -> reference point, + when the ref. point is ahead of
                            #     the CoR (d = -x_ICR); 0 = no-slip ICR at the geometric centre
  # arm base frame in the base reference frame (ground point under the geometric centre)
  arm_mount_xyz: [0.25, 0.0, 0.75]   # [P] deck 0.75 m above ground, 0.25 m ahead of centre
  arm_mount_rpy: [0.0, 0.0, 0.0]     # [P]
  max_speed: 0.5            # [P] m/s, planar speed of the reference point (soft limit)
  max_yaw_rate: 0.6         # [P] rad/s (soft limit)
  max_track_speed: 0.5      # [P] m/s, |v_left|, |v_right| limit of the controller
  # geometry for the URDF / simulator [P]
  mass_kg: 1060.0           # [P] carrier 900 kg + controller ~150 kg (+ arm 440 = 1.5 t)
  com_xyz: [-0.10, 0.0, 0.45]        # [P] carrier centre of mass
  length: 1.6               # [P] m, hull length
  width: 0.7                # [P] m, hull width between the tracks
  hull_height: 0.5          # [P] m, hull box from deck_height - hull_height up to the deck
  track_length: 1.35        # [P] m, ground-contact length
  track_width: 0.25         # [P] m, shoe width
  track_height: 0.45        # [P] m

planner:
  # receding-horizon weights of the paper, Sec. IV-C footnote 3 [S]
  R_diag: [1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
  Qf_diag: [3.0, 3.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  ee_hold_gain: 2.0         # [P] 1/s, k_ee in v_ref = -k_ee (r_ee - r_hold)
  limit_weight: 100.0       # [P] soft joint/speed limit penalty weight
  horizon_s: 15.0           # [S] moving horizon length of the IF1 experiments
  # docking term w (sqrt(|e|^2 + eps^2) - eps) on the terminal base position error e [P]:
  # not in the paper. With Qf alone a sideways error below ~2 R / (Qf T) ~ 4 cm is not worth
  # the non-holonomic manoeuvre that removes it (docs/models.md); 0 disables it.
  docking_weight: 3.0       # [P] 1/m (cost per metre of final position error)
  docking_eps_m: 0.01       # [P] m, quadratic below ~eps
