# IF2 legged/wheeled base (Sec. III-A): 26 DoF kinematic model (plain YAML, slq_mpc.models.if2).
# No IF2 dimensions are published: every geometric value is a proposal [P] sized like a
# ~2 m construction platform; the cost weights are the paper's [S] (Sec. III-B, footnote 1).
# Units: m, rad (*_deg converted on load), s.

geometry:
  # hip-yaw axis positions in the trunk frame B (x forward, y left, z up), legs LF, RF, LH, RH
  hips_xyz:                                   # [P]
    - [0.60, 0.40, 0.0]
    - [0.60, -0.40, 0.0]
    - [-0.60, 0.40, 0.0]
    - [-0.60, -0.40, 0.0]
  hip_offset: 0.20        # [P] horizontal link hip-yaw -> hip-pitch axis, pointing away from
                          #     the trunk centre in x (front legs +x, hind legs -x)
  leg_length: 0.50        # [P] hip pitch -> steer axis at zero prismatic extension
  steer_offset: 0.10      # [P] steer joint -> wheel centre, along the steer axis (down)
  wheel_radius: 0.20      # [P] ideal thin disc

limits:                   # soft limits [P]
  hip_yaw_deg: [-90.0, 90.0]
  hip_pitch_deg: [-60.0, 60.0]
  prismatic: [-0.20, 0.30]   # m, + extends the leg downwards
  steer_deg: [-270.0, 270.0]
  joint_speed_deg_s: 90.0    # hip yaw / pitch / steer
  prismatic_speed: 0.3       # m/s
  base_speed: 0.5            # m/s, each component of v_B
  base_rate: 0.6             # rad/s, each component of omega_B
  limit_weight: 100.0

planner:                  # weights of the paper, Sec. III-B footnote 1 [S]
  R_default: 1.0
  R_base_translation: 3.0
  Qf_default: 10.0
  Qf_base_position: 100.0
  Qf_wheel_spin: 0.0

start:                    # plausible start configuration [P]: legs vertical, wheels ahead
  hip_yaw: 0.0
  hip_pitch: 0.0
  prismatic: 0.0
  steer: 0.0
