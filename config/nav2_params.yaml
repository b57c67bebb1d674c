# The controller_server section of a Nav2 params file, for the mpc_follower controller.
#
# Paste it over the controller_server section of your Nav2 params file (keep your own
# values), then start this package's controller in place of nav2_controller's
# controller_server (docs/nav2.md, "Using it with Nav2"):
#
#   controller --ros-args -r __node:=controller_server --params-file config/nav2_params.yaml
#
# Nav2's layout: controller_server's own parameters at the top, the checkers by name with
# their `plugin:`, and the controller plugin's parameters under its name (FollowPath). The
# plugin's parameters are this controller's, docs/parameters.md (there without the
# `FollowPath.` prefix, the name they have at run time: `ros2 param set /controller_server
# desired_linear_vel 0.3`). A name the node does not know is a warning naming the closest
# one it has; a value that Nav2 has but that does nothing here is said at start-up.
controller_server:
  ros__parameters:
    controller_frequency: 20.0        # Hz; the MPC's step is 1 / controller_frequency
    odom_topic: odom
    speed_limit_topic: speed_limit
    enable_stamped_cmd_vel: false     # Jazzy's bringup publishes Twist (true: TwistStamped)
    progress_checker_plugins: ["progress_checker"]
    goal_checker_plugins: ["general_goal_checker"]
    controller_plugins: ["FollowPath"]

    # Becomes the controller's progress watch (required_movement_radius,
    # movement_time_allowance): a goal ends with FAILED_TO_MAKE_PROGRESS (105) when the
    # robot has not moved this far in this time (near the goal: come nearer to it).
    progress_checker:
      plugin: "nav2_controller::SimpleProgressChecker"
      required_movement_radius: 0.5
      movement_time_allowance: 10.0
    # Becomes the controller's goal tolerance (xy_goal_tolerance, yaw_goal_tolerance). The
    # robot still drives to the path's end (the MPC's reference ends there) and the goal
    # counts only once it is at rest (FollowPath.trans_stopped_velocity): the tolerance
    # decides when a robot that stopped short has arrived. StoppedGoalChecker is taken too
    # (its trans_stopped_velocity and rot_stopped_velocity then win over FollowPath's).
    general_goal_checker:
      plugin: "nav2_controller::SimpleGoalChecker"
      stateful: true
      xy_goal_tolerance: 0.25
      yaw_goal_tolerance: 0.25

    FollowPath:
      plugin: "mpc_follower::MpcFollower"
      # ------------------------------------------------------------ the MPC
      horizon: 20                       # steps, 2..500
      desired_linear_vel: 0.5           # m/s, cruise speed along the path
      min_linear_vel: 0.0               # m/s, lower bound on v without allow_reversing
      max_linear_vel: 1.0               # m/s
      max_angular_vel: 2.0              # rad/s
      max_linear_accel: 1.0             # m/s^2
      max_angular_accel: 4.0            # rad/s^2
      max_linear_decel: 0.0             # m/s^2, braking, positive; 0: max_linear_accel
      max_angular_decel: 0.0            # rad/s^2, braking, positive; 0: max_angular_accel
      max_lateral_accel: 1.0            # m/s^2, v^2 * curvature below this
      min_approach_linear_velocity: 0.05  # m/s
      state_weights: [10.0, 10.0, 1.0]  # x, y, heading
      input_weights: [0.1, 0.1]         # v - v_ref, w - w_ref
      terminal_weight: 5.0
      allow_reversing: false
      wheel_separation: 0.3             # m
      max_wheel_speed: 0.0              # m/s, 0: no wheel-speed limit
      path_resolution: 0.02             # m
      max_fallback_steps: 3
      solver_max_iter: 4000
      solver_eps: 0.0001
      # ------------------------------------------------------------ turning and the start
      use_rotate_to_heading: true       # turn in place first where the path is far off ahead
      rotate_to_heading_angular_vel: 1.8  # rad/s
      rotate_to_heading_min_angle: 0.785  # rad
      reference_speed_ratio: 0.0        # |v| <= this x the reference speed (0: off)
      path_approach_time: 0.0           # s: the reference closes an offset this fast (0: off)
      # ------------------------------------------------------------ the goal at rest
      trans_stopped_velocity: 0.02      # m/s: at rest below this (the goal counts then)
      rot_stopped_velocity: 0.05        # rad/s
      # ------------------------------------------------------------ the drive train
      # RPP's names (they map onto linear_delay, angular_delay, the time constants, gains and
      # deadbands: docs/nav2.md); measure them with `excite` and `identify`
      # (docs/drive_train.md), or leave the monitor to estimate and apply them as it drives.
      latency_compensation:
        enabled: true
        linear:
          delay: 0.0                    # s
          time_constant: 0.0            # s
          gain: 1.0                     # actual over commanded v
          deadband: 0.0                 # m/s
        angular:
          delay: 0.0
          time_constant: 0.0
          gain: 1.0
          deadband: 0.0                 # rad/s
      input_delay: 0.0                  # s: the dead time of an axis whose delay is < 0
      apply_drive_train_estimate: true  # the monitor's dead times, lags and gains applied
      odom_twist_blend: 0.5             # 0: plan from the prediction, 1: from odometry's twist
      # ------------------------------------------------------------ inputs and outputs
      odom_timeout: 0.5                 # s: older odometry stops the robot
      path_durability: transient_local  # the `path` topic's (beside follow_path)
      odom_frame_id: ''
      robot_base_frame: base_link
      publish_predictions: true
      # The odometry's own latency compensation (the flat `latency_compensation`, true by
      # default) cannot be written beside the latency_compensation block above in YAML:
      # `latency_compensation: false` in place of the block turns it off.
      max_odom_latency: 0.1             # s
      transform_tolerance: 1.0          # s (transform_timeout here)
      # ------------------------------------------------------------ obstacles
      observation_sources: scan         # 'scan', 'costmap' or 'scan costmap'
      local_costmap_topic: local_costmap/costmap
      costmap_timeout: 1.0              # s (Nav2: always_send_full_costmap: True)
      lethal_cost_threshold: 100        # 0-100: 100 lethal, 99 inscribed (docs/obstacles.md)
      allow_unknown: true               # unknown cells (-1) are free
      use_collision_detection: true     # false on a robot without a laser on `scan`
      scan_timeout: 0.5                 # s
      robot_radius: 0.2                 # m, or:
      footprint: ''                     # '[[x, y], ...]' in the base frame, as Nav2's
      collision_margin: 0.05            # m
      sample_spacing: 0.02              # m
      unseen_is_obstacle: true
      unseen_resolution: 0.05           # m
