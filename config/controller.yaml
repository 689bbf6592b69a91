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
    # base-pose Kalman filter (per axis): process noise per s of dead reckoning,
    # measurement noise per 20 Hz pose (2-3 mm, ~0.17 deg white noise)
    pos_process_noise: 1.0e-4       # [m^2/s]
    yaw_process_noise: 3.0e-5       # [rad^2/s]
    pos_meas_noise: 9.0e-6          # [m^2]
    yaw_meas_noise: 9.0e-6          # [rad^2]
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
    executor: single                # single (SingleThreadedExecutor) | events (rclpy.experimental
                                    # .EventsExecutor; not checked with use_sim_time)
