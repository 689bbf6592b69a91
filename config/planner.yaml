# Outer-loop planner node (slq_mpc.ros.planner_node). ROS params-file format.
# Weights, horizon and the end-effector gain default to config/if1.yaml `planner:` (paper
# Sec. IV-C: R = diag(1, 1, 1, 0.1 x6), Qf = diag(3, 3, 3, 0 x6), 15 s horizon); set
# R_diag / Qf_diag / horizon_s / ee_hold_gain here to override them for the node.
# Live-reconfigurable: everything not marked read-only in docs/ros_interface.md.
planner:
  ros__parameters:
    replan_rate_hz: 100.0           # [Hz] upper bound; solves run back to back below it
    ee_mode: hold                   # hold (keep the EE position at goal arrival) | free
    ee_form: velocity               # velocity (g1, v_ee = -k_ee (r_ee - r_hold)) | position (g2)
    max_iterations_initial: 8       # SLQ iterations after a new goal (paper: up to 8)
    max_iterations_warm: 3          # warm-started replans (paper: 1-3)
    waypoint_tolerance_m: 0.15      # [m] goal path: advance to the next waypoint inside this
    docking_tolerance_m: 0.005      # [m] final waypoint this close once (and heading within
    docking_yaw_tolerance_rad: 0.01 # [rad] this): docking term off until the next goal
                                    # (docking_weight: config/if1.yaml)
    state_timeout_s: 0.5            # [s] no replanning with an older base/joint state
    solver_section: receding_horizon   # SLQ settings: this section of config/solver.yaml
    accepted_frames: [world, odom, map]   # goals / odometry in other frames are rejected
    plan_frame: world
    joint_names: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6]
    odom_topic: /slq_mpc/base_estimate   # the controller's filtered pose (raw: /odom)
    joint_states_topic: /joint_states
    goal_pose_topic: /goal_pose
    goal_path_topic: /goal_path
    plan_topic: /slq_mpc/plan
    planned_path_topic: /slq_mpc/planned_path
    planned_path_max_poses: 200
    diagnostics_rate_hz: 2.0        # [Hz]
    executor: events                # events (rclpy.experimental.EventsExecutor) | single
    max_goal_distance_m: 20.0       # [m] goals farther from the base are rejected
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
