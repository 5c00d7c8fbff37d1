# Defaults of `ldog_experiment` (ldog_tools/experiments/experiment_config.py validates every key).
# SI units (m, s, N s) unless a key says cm. Paper Sec. V; see docs/results.md "Experiments with servo: host".
ldog_experiment:
  trial:
    # The Table I trial: a flat approach, an unperceived box (config/courses.yaml
    # obstacle_footprint, 5 x 10 cm) under the left feet's swing path. A trial is made as
    # short as the question allows: the robot starts with its front feet `approach` before
    # the obstacle's near edge and the goal is obstacle_x + body_length + goal_margin, so
    # that at the goal (reached within contract.GOAL_TOLERANCE) all four feet are past it.
    course: flat
    obstacle_x: 0.45          # m, obstacle centre (course frame)
    obstacle_y: 0.06          # m, under the left feet (nominal foot y = +0.060)
    approach: 0.06            # m, front foot centre to the obstacle's near edge at the start
    body_length: 0.30         # m, LittleDog is about 0.30 m long
    goal_margin: 0.02         # m
    # The box enters the physics world when a robot link first comes within this distance of
    # its footprint up to 10 cm (SimConfig obstacle_reveal_distance; Bullet processes contacts
    # closer than 0.02 m): before that nothing depends on its height, so the heights of one
    # controller and seed share that prefix, simulated once (docs/results.md "Experiments with servo: host").
    obstacle_reveal_distance: 0.03  # m
    # The controller's servo setting (config/controller.yaml `servo`): onboard (the paper's: a
    # 100 Hz host and the sim's on-board servo) or host (the whole torque every 2 ms); `--servo`.
    # It is part of each trial's spec: a result folder resumed with the other setting re-runs.
    servo: onboard
    # time limit: the plan's end plus ldog_tools.bringup.batch.PLAN_END_MARGIN
  variation:
    # Per-trial variation, drawn from the trial's seed (the same seed gives the same draws
    # to every controller and height: paired comparisons). Uniform half-ranges:
    obstacle_x_jitter: 0.01   # m
    obstacle_y_jitter: 0.01   # m
    start_x_jitter: 0.01      # m
    start_y_jitter: 0.01      # m
    start_yaw_jitter: 0.05    # rad (2.9 deg), body heading at the start; the controller enters the
                              # plan's heading from it (controller.yaml heading_blend_time)
    friction_jitter: 0.1      # foot friction coefficient, around config/sim.yaml's 0.8
    # Sensor noise (standard deviations), seeded by the simulator with the trial seed:
    noise_joint_angle: 0.0005     # rad (a 12-bit encoder step is ~0.0015)
    noise_joint_velocity: 0.01    # rad/s
    noise_foot_force: 0.05        # N
    noise_mocap_position: 0.0     # m; off: 0.0002 (white, per tick) made HG-PD fall on flat ground
                                  # (docs/method.md, [choice] "No motion-capture noise in the experiments")
  sim:
    # Further config/sim.yaml keys for every trial's simulator (validated there); `--sim-param
    # KEY=VALUE` adds to them. A trial sets course, seed, obstacle, start pose, friction and
    # noise itself. Default: none, the ideal joints of config/sim.yaml (joint_damping 0); e.g.
    # joint_damping: 0.02 models geared motors' damping (docs/results.md "Experiments with servo: host").
    params: {}
  table1:
    heights_cm: [1, 2, 3, 4, 5, 6, 7]
    trials: 3
    first_seed: 0
    # Swing clearance of the Table I walks (planner `clearance`, foot bottom above the perceived,
    # flat ground): the swing passes over the tallest box, so the foot comes down on the
    # unperceived box (the paper's test: an unexpected foothold height) instead of striking its
    # side. With config/planner.yaml's 0.025 every swing hits the side from 3 cm (docs/results.md "Experiments with servo: host").
    swing_clearance: 0.06     # m
  quick:
    # `--quick` (tests, CI): 3 controllers x 3 heights x 1 trial; 0 cm (no obstacle) is the
    # reference walk: LG-F/ID reaches the goal there with a third of LG-PD's foothold error
    controllers: ["HG-PD", "LG-PD", "LG-F/ID"]
    heights_cm: [0, 1, 3]
    trials: 1
  terrains:
    courses: ["steps", "gap", "slope", "barrier", "rocks", "round_rocks", "logs"]
    controllers: ["LG-F/ID", "HG-PD"]
    trials: 1
  mismatch:
    # controller model: every mass and inertia x (1 + level), trunk COM shifted by com_offsets_x
    levels: [-0.3, -0.15, 0.0, 0.15, 0.3]
    com_offsets_x: [0.0, 0.01]    # m, body frame x
    controllers: ["LG-ID", "LG-F/ID", "MG-ID", "MG-PD"]
    height_cm: 0                  # no obstacle: the model error alone
    trials: 1
  push:
    # lateral (+y) force on the body for `duration` from `time` after the start; the trial
    # passes if the robot has not fallen `survive` seconds after the push began
    # impulse 0 is the walk without a push: a controller that falls then is not tested by pushes
    impulses: [0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.6]   # N s
    duration: 0.1             # s
    time: 4.0                 # s of sim time (the walk starts at the planner's start_delay)
    survive: 3.0              # s
    controllers: ["HG-PD", "MG-PD", "LG-ID", "LG-F/ID"]
    trials: 1
  tracking:
    controller: "LG-F/ID"
    joint: "lf_knee"
    height_cm: 0
