# Defaults of the ldog_sim node (all are SimConfig fields, validated there).
ldog_sim:
  ros__parameters:
    course: flat
    mode: lockstep            # lockstep | realtime
    seed: 0
    control_period: 0.01      # s, the host tick: 100 Hz (the controller's onboard_control_period;
                              # servo: host runs at its host_control_period 0.002)
    physics_period: 0.001     # s, 1 kHz physics
    servo_period: 0.001       # s, the on-board servo (ldog_sim/servo.py): a whole multiple of
                              # physics_period dividing control_period
    servo_hold_time: 0.0      # s after a command's time during which the servo's position reference
                              # follows the commanded velocity; then it holds (0 = zero-order hold)
    gui: false
    urdf: ""                  # empty: the package's urdf/littledog.urdf
    start_x: 0.0
    start_y: 0.0
    start_yaw: 0.0            # rad, body heading at the start (about world z)
    obstacle_height: 0.0      # m; 0 = no unperceived obstacle (paper: 0.01 ... 0.07)
    obstacle_x: 0.45
    obstacle_y: 0.06
    obstacle_reveal_distance: 0.0 # m; > 0: the obstacle enters the world when a robot link first comes this
                              # close to its footprint up to 10 cm (SimConfig; 0 = there from the start)
    foot_friction: 0.8        # friction coefficient of a foot on the terrain and the obstacles
    leg_friction: 0.4         # the same for the trunk, thighs and lower legs (an assumption: docs/method.md)
    contact_model: rigid      # rigid (Bullet's default) | compliant (spring-damper feet, below)
    contact_stiffness: 26000.0 # N/m, compliant only: Hertz stiffness of a 1 cm rubber sphere at a quarter of the weight
    contact_damping: 58.0     # N s/m, compliant only: restitution 0.5 against a quarter of the robot's mass
    joint_damping: 0.0        # N m s / rad
    joint_friction: 0.0       # N m
    contact_threshold: 0.5    # N, normal force above which a foot is in contact
    noise_joint_angle: 0.0    # rad (standard deviation)
    noise_joint_velocity: 0.0 # rad/s
    noise_foot_force: 0.0     # N
    noise_gyro: 0.0           # rad/s
    noise_accel: 0.0          # m/s^2
    noise_mocap_position: 0.0 # m
    latency_ticks: 0          # sensor latency in control (host) ticks of control_period
    fall_height: 0.06         # m, body this close to the terrain = fallen
    fall_tilt: 1.0            # rad, body tilt beyond this = fallen
    fall_speed: 0.6           # m/s, body COM faster than this = fallen (thrown: a contact solver kick sent
                              # one Table I robot 0.45 m in 0.5 s; walks to the goal stay below 0.3 m/s); 0 = off
    command_timeout: 1.0      # s (wall clock) without a command before the safe stop (below)
    map_resolution: 0.01      # m, perceived height map export
    duration: 0.0             # s of sim time, 0 = until stopped
    wait_for_controller: true # hold tick 0 until the first command arrives
    tf_period: 0.02           # s, /tf (link poses for a viewer) every this long: 50 Hz; a whole multiple
                              # of control_period
    # --- the ldog_sim node's safe stop (ldog_sim/safe_stop.py; not SimConfig) ---
    # After command_timeout without a command the last command fades out over safe_ramp_time
    # into joint damping -safe_damping_kd * qdot, clamped to +-safe_torque_limit.
    safe_damping_kd: 0.05     # N m s/rad (the controller's damping_kd)
    safe_torque_limit: 1.0    # N m per joint, (0, 3]
    safe_ramp_time: 0.05      # s, 0 = at once
