# PyBullet IF1 simulator node (slq_mpc.ros.simulator_node); ROS params-file format.
# Units: m, rad, s, Hz. Slip / noise magnitudes are proposals [P] from
# /work/shared/reference/if1-model.md (no published IF1 figures); see docs/simulator.md.
# Every slip / noise term at 0 (and noise_enabled: false) gives the exact no-slip
# two-wheel model with the planner's b and d from config/if1.yaml.
simulator:
  ros__parameters:
    seed: 0                      # one numpy Generator for all randomness
    gui: false                   # PyBullet GUI instead of headless DIRECT
    physics_rate_hz: 500.0       # physics step
    clock_rate_hz: 250.0         # /clock rate (divides physics_rate_hz; >= the 250 Hz controller)
    real_time_factor: 1.0        # sim s per wall s; 0 (or < 0) = as fast as possible
    executor: events             # events (EventsExecutor: 42 -> 31 % CPU at real time) | single
    max_catch_up_s: 0.004        # wall lag still caught up by stepping without sleep; beyond
                                 # it sim time slows (no command-free burst of steps) [s]
    command_timeout_s: 0.5       # stale commands -> zero [s]
    command_rate_hz: 250.0       # the controller's rate: gaps > 2 periods are counted [Hz]
    initial_state: [0.0, 0.0, 0.0, 0.0, 0.3, -0.3, 0.0, 0.8, 0.0]   # x_c, y_c, theta, q1..q6
    odom_rate_hz: 20.0           # fiducial pose estimate (RCARS-like) [Hz]
    joint_state_rate_hz: 250.0   # arm encoders [Hz]
    ground_truth_rate_hz: 100.0  # Total-Station-like truth [Hz]
    noise_enabled: true
    track:
      time_constant_s: 0.05      # belt speed lag [s] [P]
      max_speed_m_s: 0.6         # belt speed clip [m/s] [P]
    arm:
      time_constant_s: 0.1       # limited-gain joint velocity lag [s] [P] (paper Sec. V)
      max_accel_rad_s2: 2.0      # joint acceleration limit [rad/s^2] [P]
      max_torque_nm: 10000.0     # PyBullet motor torque limit [N m] (URDF effort)
    slip:
      chi: 1.3                   # ICR expansion [-] (1.2-1.6 proposed; 1.41-1.47 measured P3-AT)
      longitudinal: 0.03         # belt speed loss ratio [-]
      lateral_skid_s: 0.1        # side skid per centripetal accel [s]
      cor_offset_m: 0.03         # static CoR mismatch vs. the planner's d [m]
      cor_gain: 0.5              # CoR shift per m of CoM shift along base x [-]
      cor_shift_max_m: 0.1       # clip of that shift [m]
      stick_rate_hz: 0.0         # track sticking onsets per track [1/s] (Fig. 5: e.g. 0.2)
      stick_duration_s: 1.0      # mean sticking episode [s]
      stick_fraction: 0.5        # speed lost while stuck [-]
    noise:
      white_xy_std_m: 0.0025     # [m] per axis
      white_yaw_std_rad: 0.0026  # [rad] (0.15 deg)
      bias_rw_m: 0.001           # [m/sqrt(s)]
      bias_clip_m: 0.005         # [m]
      bias_yaw_rw_rad: 0.0002    # [rad/sqrt(s)]
      bias_yaw_clip_rad: 0.001   # [rad]
      jump_rate_hz: 0.05         # Poisson jumps [1/s]
      jump_min_m: 0.01           # [m]
      jump_max_m: 0.03           # [m]
      jump_yaw_min_rad: 0.0035   # [rad] (0.2 deg)
      jump_yaw_max_rad: 0.0087   # [rad] (0.5 deg)
      jump_decay_s: 1.0          # re-convergence time constant after a jump [s]
      dropout_rate_hz: 0.05      # Poisson dropout onsets [1/s]
      dropout_min_s: 0.1         # [s]
      dropout_max_s: 0.4         # [s] (+ one 50-ms period < the nodes' 0.5-s state timeouts:
                                 # normal dropouts are ridden through; 0.5-2 s ones are faults)
