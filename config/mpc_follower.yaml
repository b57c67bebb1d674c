# Parameters of the mpc_follower controller node (console script `controller`).
#
#   controller --ros-args --params-file config/mpc_follower.yaml
#
# ROS 2 parameter-file format. `/**` matches the node under any name or namespace, so the file
# still applies when the node is remapped (`-r __node:=...`) or namespaced. Give it to the
# controller only: other nodes that declare parameters of the same names (the sim has
# odom_frame_id and max_* ones) would take these values too. To scope it to one node instead,
# replace `/**` with that node's full name (e.g. `/mpc_follower`).
#
# Every MpcConfig field (mpc_follower/core/config.py) is a parameter of the same name; values
# are validated together by MpcConfig at start-up (an invalid file stops the node with the
# reason) and on every run-time change (`set_parameters` refuses an invalid update with the
# reason). Units are SI; angles in radians. Write floats with a decimal point (1.0, not 1).
/**:
  ros__parameters:
    # ---------------------------------------------------------------- MPC (MpcConfig)
    # Prediction horizon N [steps], 2..500.
    horizon: 20
    # Control rate [Hz], 0.5..1000; the prediction step is 1 / controller_frequency.
    controller_frequency: 20.0
    # Cruise speed along the path, before curvature and goal slow-downs [m/s], > 0,
    # <= max_linear_vel.
    desired_linear_vel: 0.5
    # Lower bound on v when allow_reversing is false [m/s], <= max_linear_vel.
    min_linear_vel: 0.0
    # Upper bound on |v| [m/s], > 0.
    max_linear_vel: 1.0
    # Upper bound on |w| [rad/s], > 0.
    max_angular_vel: 2.0
    # Bound on |dv/dt| between consecutive inputs and against the last command [m/s^2], > 0.
    max_linear_accel: 1.0
    # Bound on |dw/dt| between consecutive inputs [rad/s^2], > 0.
    max_angular_accel: 4.0
    # The reference speed is limited so that v^2 * curvature stays below this [m/s^2], > 0.
    max_lateral_accel: 1.0
    # Floor of the reference speed near the goal and at cusps, and of |v| in the
    # linearization (keeps it controllable) [m/s], > 0, <= max_linear_vel.
    min_approach_linear_velocity: 0.05
    # Diagonal of Q: weights on the x, y and heading errors [-], >= 0 (x and y not both 0).
    state_weights: [10.0, 10.0, 1.0]
    # Diagonal of R: weights on v - v_ref and w - w_ref [-], > 0.
    input_weights: [0.1, 0.1]
    # Multiplier of Q on the last predicted state [-], >= 0.
    terminal_weight: 5.0
    # The goal is reached within this distance of the path end [m], >= 0.001.
    xy_goal_tolerance: 0.05
    # Drive backwards along path sections that go backwards (cusps); then v >= -max_linear_vel.
    allow_reversing: false
    # Distance between the wheels, used by the wheel-speed limit [m], >= 0
    # (> 0 when max_wheel_speed is set).
    wheel_separation: 0.3
    # Limit |v| + |w| * wheel_separation / 2 [m/s], >= 0; 0 disables the limit.
    max_wheel_speed: 0.0
    # Arc-length spacing at which a new path is resampled [m], >= 0.0001.
    path_resolution: 0.02
    # After a failed solve, apply the previous plan shifted by one step at most this many
    # consecutive times, then stop [steps], 0..100.
    max_fallback_steps: 3
    # OSQP iteration limit per tick, 10..100000.
    solver_max_iter: 4000
    # OSQP absolute and relative tolerance, 1e-9..0.1.
    solver_eps: 0.0001
    # With a goal heading (the path's last orientation, unless every pose has the identity
    # orientation), the robot turns in place to within this of it at the goal [rad],
    # 0.001..pi.
    yaw_goal_tolerance: 0.25
    # ---------------------------------------------------------------- never a silent stall
    # The goal counts as reached only once odometry's |v| is at most this [m/s], 1e-4..1;
    # the final turn to the goal heading starts there.
    trans_stopped_velocity: 0.02
    # ... and its |w| at most this [rad/s], 1e-4..2.
    rot_stopped_velocity: 0.05
    # Progress watch: the robot must move this far [m], 0.001..100, within
    # movement_time_allowance (near the goal: come nearer to it), or it re-approaches the
    # goal, then stops with status no_progress and the reason.
    required_movement_radius: 0.5
    # Progress watch: the time allowed [s], 0..3600; 0 = no watch.
    movement_time_allowance: 10.0
    # ---------------------------------------------------------------- turning in place first
    # At the start of a path, turn in place to the path's heading (the one it is driven with;
    # backwards on a reversed section) when the heading error exceeds
    # rotate_to_heading_min_angle, then follow it (Nav2 RPP's names).
    use_rotate_to_heading: true
    # The fastest turn in place to the path [rad/s], 0.001..100 (max_angular_vel bounds it too).
    rotate_to_heading_angular_vel: 1.8
    # The heading error to the path above which it turns in place first [rad], 0..pi.
    rotate_to_heading_min_angle: 0.785
    # Bound on |v| as a multiple of the window's fastest reference speed, 0 or >= 1; 0 = none
    # (a robot off the path does not race to it at max_linear_vel).
    reference_speed_ratio: 0.0
    # Off the path, the reference closes the offset across it exponentially with this time
    # constant [s], 0..100, instead of at once; 0 = the path itself.
    path_approach_time: 0.0
    # ---------------------------------------------------------------- drive train
    # Dead time between a command and its effect [s], 0..2: the controller predicts the state
    # when its command takes effect and plans from there (measure it with `identify`).
    input_delay: 0.0
    # First-order lag from the commanded to the actual v [s], 0..10; 0 = none.
    linear_time_constant: 0.0
    # First-order lag from the commanded to the actual w [s], 0..10; 0 = none.
    angular_time_constant: 0.0
    # Dead time of v [s], ..2; < 0 = input_delay (the plan starts after the longer axis').
    linear_delay: -1.0
    # Dead time of w [s], ..2; < 0 = input_delay.
    angular_delay: -1.0
    # The base's actual over commanded v at steady state, 0.05..20: the command sent is the
    # planned motion over the gain.
    linear_gain: 1.0
    # The same for w, 0.05..20.
    angular_gain: 1.0
    # Commands |v| under this do not move the base [m/s], 0..1: a planned command inside is
    # sent as the nearer of 0 and the edge; 0 = none.
    linear_deadband: 0.0
    # Commands |w| under this do not turn the base [rad/s], 0..2; 0 = none.
    angular_deadband: 0.0
    # Braking bound on |v| shrinking [m/s^2], positive (RPP's and velocity_smoother's
    # negative decelerations: drop the sign); 0 = max_linear_accel.
    max_linear_decel: 0.0
    # Braking bound on |w| shrinking [rad/s^2], positive; 0 = max_angular_accel.
    max_angular_decel: 0.0
    # Filter gain of odometry's twist at the start of each plan, 0..1: 0 = the prediction
    # alone, 1 = the measurement alone.
    odom_twist_blend: 0.5
    # Put the drive-train monitor's identified dead time and lags in place of the three above
    # as the robot drives (false: the configured ones stay; the monitor still reports them on
    # /diagnostics and warns where they differ).
    apply_drive_train_estimate: true

    # ---------------------------------------------------------------- node
    # Odometry received longer ago than this (by the node clock) is stale: zero velocity until
    # fresh odometry arrives [s], > 0. Based on the receive time, not the message stamp.
    odom_timeout: 0.5
    # Publish cmd_vel as geometry_msgs/TwistStamped (header: node clock stamp,
    # robot_base_frame) instead of Twist, as Nav2 does. Read-only (fixed at start-up).
    enable_stamped_cmd_vel: false
    # Durability of the `path` subscription. Read-only (fixed at start-up).
    #   transient_local: receives a latched path from a transient-local publisher on
    #                    connection; a volatile publisher does NOT match (a warning is logged).
    #   volatile:        matches every reliable publisher, but misses latched paths.
    path_durability: transient_local
    # If set, odometry in another frame is ignored. If empty, the frame is the odometry's
    # header.frame_id. A path in another frame (e.g. map) is followed through TF (/tf,
    # /tf_static); a path with an empty frame_id is taken to be in the odometry frame.
    odom_frame_id: ''
    # The robot's base frame: header.frame_id of the stamped cmd_vel (with
    # enable_stamped_cmd_vel), and the frame the laser's mounting is looked up in (TF
    # base_link <- the scan's frame_id).
    robot_base_frame: base_link
    # Publish ~/predicted_path and ~/reference_path (nav_msgs/Path) every tick.
    publish_predictions: true
    # Predict the odometry pose forward to the tick time (by its header.stamp age, when that
    # is between 0 and max_odom_latency) with the last command, before computing the next one.
    latency_compensation: true
    # Latency compensation only for odometry stamps at most this old by the node clock [s],
    # > 0. An older (or future) stamp is not extrapolated and is logged as clock skew (clocks
    # of other machines, use_sim_time set on one side only).
    max_odom_latency: 0.1
    # For a path in another frame than odometry's: a dynamic TF edge between the two that has
    # not been updated for this long (node clock) is a TF error, zero velocity until it is
    # [s], > 0. Static transforms never go stale; future-dated stamps are fine. (Nav2 calls
    # it transform_tolerance.)
    transform_timeout: 1.0
    # Obstacles (docs/obstacles.md). Check the way ahead against the laser scan on `scan`
    # (sensor_msgs/LaserScan, best effort) and limit the speed so that the robot can always
    # stop before it comes within collision_margin of a point; it stops (status blocked), it
    # does not swerve, and resumes when the way clears. While true the robot does not move
    # until a first scan has come: set it false on a robot without a laser.
    use_collision_detection: true
    # A scan received longer ago than this (node clock) is stale: zero velocity until a fresh
    # one arrives [s], > 0.
    scan_timeout: 0.5
    # The topic of nav2_msgs/SpeedLimit messages (Nav2's speed limits): a cap on
    # desired_linear_vel, in percent of it or in m/s, 0 for none (read-only; docs/nav2.md).
    speed_limit_topic: speed_limit
    # The obstacle sources: 'scan', 'costmap' (Nav2's local costmap) or 'scan costmap'
    # (read-only; docs/obstacles.md).
    observation_sources: scan
    # The costmap's topic (nav_msgs/OccupancyGrid; read-only).
    local_costmap_topic: local_costmap/costmap
    # A costmap older than this [s] stops the robot (Nav2: set always_send_full_costmap).
    costmap_timeout: 1.0
    # Costmap values (0-100) at or above this are obstacles: 99 inscribed, 100 lethal (use
    # 100 on a costmap with an inflation layer: docs/obstacles.md).
    lethal_cost_threshold: 99
    # Unknown costmap cells (-1) are free (true) or obstacles (false).
    allow_unknown: true
    # The odometry topic (nav_msgs/Odometry), as Nav2 controller_server's (read-only).
    odom_topic: odom
    # The robot's shape: a disc of robot_radius [m] (0.001 to 10) ...
    robot_radius: 0.2
    # ... or a polygon in the base frame, Nav2's string form, e.g.
    # '[[0.3, 0.2], [0.3, -0.2], [-0.2, -0.2], [-0.2, 0.2]]' (its convex hull is checked);
    # it overrides robot_radius when set ('' or '[]': unset).
    footprint: ''
    # The clearance the robot keeps from every scan point [m] (0 to 5).
    collision_margin: 0.05
    # Polygon footprint only: the largest motion of a footprint point between two checked
    # poses [m] (0.001 to 0.5); the polygon is inflated by half of it.
    sample_spacing: 0.02
    # What the scan does not see (behind a 270-degree laser) counts as occupied near the
    # robot: it does not drive or turn there. False: only scan points count.
    unseen_is_obstacle: true
    # Grid spacing of the virtual points that fill the unseen area [m] (0.005 to 1).
    unseen_resolution: 0.05
