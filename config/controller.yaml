# Inner-loop controller node (slq_mpc.ros.controller_node). ROS params-file format.
# Live-reconfigurable: rates, limits, timeouts, estimator noises, half gauge, log throttle.
controller:
  ros__parameters:
    control_rate_hz: 250.0          # [Hz] inner loop (paper Sec. IV-C)
    half_gauge_m: 0.0               # [m] b of eq. (10); 0.0 -> take b from config/if1.yaml
    max_track_speed: 0.5            # [m/s] |v_left|, |v_right| limit (IF1 proposal)
    # [rad/s] joints 1-6: 175, 175, 175, 250, 250, 360 deg/s (ABB IRB 4600-40/2.55)
    max_joint_speeds: [3.0543, 3.0543, 3.0543, 4.3633, 4.3633, 6.2832]
    plan_timeout_s: 1.0             # [s] plan start older than this -> zero commands
    state_timeout_s: 0.5            # [s] no base pose / joint state for this long -> zero
    # control law between the plan's nodes (equal at them): tracking = u_nom + K (x - x_nom)
    # with x_nom a cubic spline through the nodes, affine = u_ff + K x with both linear
    policy_form: tracking
    # base-pose estimator (docs/estimator.md): per axis (x, y, yaw) a Kalman filter on
    # [position, velocity scale error k, CoR offset c (x, y) / yaw-rate bias (yaw)], dead
    # reckoning from the track encoders (from the commands without them), 20 Hz poses gated
    # against jumps, a state for the pose source's wandering bias. Tuned on recorded and
    # re-simulated experiment-B runs (docs/estimator.md, sessions 3-5).
    use_track_encoders: true        # dead-reckon from track_joint_names' velocities in
                                    # /joint_states when present (else from the commands)
    track_joint_names: [track_left, track_right]   # belt speed [m/s] as velocity
    track_state_timeout_s: 0.05     # [s] older encoder speeds -> fall back to the commands
    pos_process_noise: 1.0e-8       # [m^2/s] position random walk
    yaw_process_noise: 1.0e-8       # [rad^2/s] yaw random walk
    pos_meas_noise: 6.25e-6         # [m^2] one 20 Hz pose (2.5 mm white noise)
    yaw_meas_noise: 6.8e-6          # [rad^2] (2.6 mrad = 0.15 deg)
    scale_init_std: 0.3             # [-] prior std of k for yaw (ICR expansion)
    pos_scale_init_std: 0.05        # [-] prior std of k for x, y (longitudinal slip, a few %)
    scale_process_noise: 1.0e-7     # [1/s] random walk of k
    cor_init_std: 0.1               # [m] prior std of c (sideways drift per yaw rate)
    cor_process_noise: 1.0e-5       # [m^2/s] random walk of c (CoR moves with the arm)
    yaw_bias_process_noise: 0.0     # [rad^2/s^3] yaw-rate bias random walk (0 = off)
    command_lag_s: 0.05             # [s] actuated velocity lags the command (track drives;
                                    # used only without fresh track encoder speeds)
    command_lag_delay_s: 0.0        # [s] W: a command may take effect this much later (e.g.
                                    # 0.15 on a laggy link): a step du adds (du W)^2 of
                                    # position variance; 0 = off (docs/estimator.md)
    gate_sigma: 3.0                 # [sigma] poses beyond this are rejected (jumps); 0 = off
    huber_sigma: 1.0                # [sigma] in-gate poses beyond this are down-weighted
    max_reject_s: 3.0               # [s] rejected this long -> offset taken as real, absorbed
    slip_hold_s: 1.0                # [s] poses this soon after a rejected one: position only
    jump_release_sigma: 2.0         # [sigma] a jump's tail stays rejected until below this (0 = off)
    pose_bias_std: 0.0029           # [m] std of the pose source's wandering x/y bias (state b;
                                    # the simulator's 1 mm/sqrt(s) walk clipped at 5 mm: 5/sqrt(3))
    pose_bias_yaw_std: 0.0006       # [rad] the same for yaw (1 mrad clip)
    pose_bias_time_s: 20.0          # [s] its correlation time (~clip^2 / (pi^2 D) of that walk)
    accel_std: 0.1                  # [m/s^2] unmodelled acceleration over a dead-reckoning step:
                                    # variance accel_std^2 dt^3/3 (grows over a controller stall)
    yaw_accel_std: 0.02             # [rad/s^2] the same for yaw
    accepted_frames: [world, odom, map]
    joint_names: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6]
    arm_command_joints: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6]
    track_order: [left, right]
    plan_topic: /slq_mpc/plan
    odom_topic: /odom
    joint_states_topic: /joint_states
    track_command_topic: /track_controller/commands
    arm_command_topic: /arm_controller/commands
    log_throttle_s: 1.0             # [s]
    executor: events                # events (rclpy.experimental.EventsExecutor: 33 -> 20 % CPU
                                    # at 250 Hz, sim-time ticks checked) | single
    # input gates (docs/safety.md): odometry / joint states are rejected when their header
    # stamp is older than stamp_timeout_s, more than stamp_future_tolerance_s ahead, or not
    # newer than the last accepted one; poses implying more than max_pose_speed_mps /
    # max_yaw_rate_rps (+ slack) since the last accepted pose are rejected
    stamp_timeout_s: 0.5            # [s]
    stamp_future_tolerance_s: 1.0   # [s]
    max_pose_speed_mps: 2.0         # [m/s] (IF1 drives <= 0.5 m/s; fiducial jumps 1-3 cm)
    max_yaw_rate_rps: 3.0           # [rad/s]
    pose_jump_slack_m: 0.1          # [m]
    pose_jump_slack_rad: 0.1        # [rad]
    pose_reinit_s: 2.0              # [s] no plausible pose for this long -> accept (relocalise)
    max_tracking_error_m: 1.0       # [m] estimate this far from the plan -> zero commands
