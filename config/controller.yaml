# Defaults of the ldog_controller node; ControllerConfig.from_params validates this mapping
# less the node's own keys (ldog_control/control_law.py). Units SI; joint order and types per msg_defs.contract.
ldog_controller:
  ros__parameters:
    # --- the ldog_controller node itself (ldog_control/node.py; not ControllerConfig) ---
    wait_for_plan: false    # true: answer no state before a plan arrives (ldog_walk sets it)
    # Answer no state before the command and diagnostics publishers each have this many matched
    # subscriptions (ldog_walk: 2 while recording, so the bag has the first command); once met it
    # is not checked again. 0 = do not wait.
    wait_for_subscribers: 0
    sway_amplitude: 0.0     # without a plan: sideways body sway amplitude (m), 0 = hold still
    sway_period: 2.0        # ... and its period (s)
    # --- ControllerConfig ---
    # One of the paper's twelve controllers: HG|MG|LG - PD|F|F/ID|ID (MG = HG/2, LG = HG/6
    # for kp and kd). LG-F/ID is the paper's most robust one.
    variant: "LG-F/ID"
    # --- servo setting (paper Sec. III.A) ---
    # onboard: every control_period the host sends references q_d, q̇_d, feed-forward u_ID,
    # gains K_P, K_D and, for the force laws, F̂ and K_F; the simulator's on-board servo
    # evaluates eqs. (6) and (9) every servo_period (config/sim.yaml). host: the host sends
    # the whole joint torque every control_period (a pure torque command). Each setting has
    # its own block below (<servo>_control_period, HG gains per joint type, K_F); the sim's
    # control_period must equal the block's (ldog_walk --servo and ldog_experiment set both).
    servo: onboard
    # HG ("high gain") PD gains per joint type, N m/rad and N m s/rad; MG = HG/2, LG = HG/6.
    # onboard, the rule (docs/method.md "Gains"): HG is the stiffest K_P of the grid
    # {16, 24, 32, 48, 56, 64, 96, 128}, with K_D = 2 zeta sqrt(K_P I), zeta = 0.5 and
    # I = 5.7e-5 kg m^2 (the shank about the knee, the lightest link), for which HG-PD reaches
    # the goal on flat ground with a mean foothold error <= 2 mm in each of the tuning seeds
    # 200-203 (Table I trial settings, in-process, servo_hold_time 0). Mean foothold error (mm):
    #   K_P  16: 2.94   24: 1.66   32: 1.12   48: 1.14   56, 64: fall at the start (all 4 seeds)
    # -> HG 48 / 0.0523. At 56 the servo's explicit 1 kHz loop is unstable on the shank.
    onboard_control_period: 0.01   # s, 100 Hz host (the paper's)
    onboard_kp_hip_roll: 48.0
    onboard_kp_hip_pitch: 48.0
    onboard_kp_knee: 48.0
    onboard_kd_hip_roll: 0.0523
    onboard_kd_hip_pitch: 0.0523
    onboard_kd_knee: 0.0523
    onboard_kf: 0.5
    # host: the gains tuned for a PD sampled every 2 ms across processes, with in-process walks
    # (ldog_tools.bringup.batch.run_walk, flat, 0.4 m goal, 12 s, planner m_s 0.04) of HG-PD:
    #   kp/kd  8/0.03: 37 mm mean foothold error, does not get far;  12/0.03: 7.5 mm;
    #   16/0.03: 6.3 mm, min margin 22 mm (chosen);  16/0.02: 10 mm;  20/0.03: 22 mm;
    #   24/0.03: 21 mm;  16/0.04, 24/0.05, 40/0.05: unstable (falls / large errors).
    # kd is bounded by the sampled loop: kd < ~2 I/dt for the lightest link (the shank
    # about the knee, I ~ 5.7e-5 kg m^2; dt = 2 ms) gives kd < ~0.057, less with kp high.
    host_control_period: 0.002     # s, 500 Hz
    host_kp_hip_roll: 16.0
    host_kp_hip_pitch: 16.0
    host_kp_knee: 16.0
    host_kd_hip_roll: 0.03
    host_kd_hip_pitch: 0.03
    host_kd_knee: 0.03
    # Eq. (9) force-control gain K_F (dimensionless, not scaled by the gain set); the term is
    # +K_F J_f^T (F_measured - F_predicted), which makes a leg yield to unexpected contact.
    # Must stay < 1 (stiff contact closes a one-tick loop F[n+1] ~ F0 - K_F F[n]): 1.0
    # chattered while standing in PyBullet, 0.7 disturbed HG-F, 0.5 was clean for all four
    # F variants. 0.5 cuts unexpected forces to 2/3 (quasi-static 1/(1+K_F)).
    host_kf: 0.5
    # Fraction of the URDF effort limit (3 N m) the clamped command may use, (0, 1].
    effort_limit_scale: 1.0
    # Safety state (stale state or tilted body): joint damping only, N m s/rad.
    damping_kd: 0.05
    # Seconds (wall clock) without a fresh robot state before the safety state.
    state_timeout: 0.5
    # Body tilt (rad, angle between body z and world z) beyond which: safety state.
    tilt_limit: 0.8
    # Inverse-dynamics algorithm: qr (eqs. 3-4-7 as written, the paper's) or kkt (the same
    # numbers by one LU of the KKT system, faster; see ldog_control/inverse_dynamics.py).
    id_method: qr
    # How the ID splits the load between the stance feet: min_torque (eq. 4 as written, the
    # smallest joint torques) or min_tangential (the same motion, internal forces chosen for
    # the least horizontal foot forces, so raised or inclined feet do not slip; docs/method.md).
    force_distribution: min_tangential
    # A stance foot's held touch-down height follows the foot down when it is measured lower (it
    # slid off the edge it first touched; ldog_control/foot_targets.py). false: held where it touched.
    follow_foot_down: true
    # An anchored stance foot standing more than 5 mm (ANCHOR_RELEASE_HEIGHT) above its planned foothold, on
    # something the map does not show, and measured 2 mm (ANCHOR_DROP) below its anchor has slid off it (a
    # box's edge): its anchor is released and its held height follows it down, so it aims at the planned
    # foothold at its own height until it is still again. A foot on its planned ground keeps its anchor
    # (ldog_control/foot_targets.py). false: the anchor holds its height, and follow_foot_down acts only
    # before a stance's first anchor.
    anchor_follow_down: true
    # A still stance foot's anchor moves to where the foot is at most ANCHOR_MAX_SPEED fast (2 cm/s), so
    # after a slip the leg's reference catches up over several ticks instead of in one step
    # (ldog_control/foot_targets.py). false: the anchor jumps to the foot once it reads as still.
    anchor_rate_limit: true
    # A descending swing foot measured 1.5 cm (BLOCKED_GAP) above its target is held up by its lower leg
    # (on a box's edge): its target stops descending there, as for a foot that touched down early
    # (ldog_control/foot_targets.py). false: the swing goes on down to the planned foothold.
    blocked_touchdown: true
    # A leg whose foot Jacobian's smallest singular value is below 0.01 m/rad (nearly stretched) maps its
    # foot's rates to joint rates and accelerations by damped least squares, bounded, instead of the exact
    # inverse, which grows without bound (ldog_control/desired_state.py). false: the exact inverse always.
    damped_rates: true
    # A foot target out of the leg's reach gives the nearest posture, the leg stretched towards it
    # (with damped_rates; ldog_control/desired_state.py). false: a miss beyond 5 mm is an error, and
    # 0.1 s of them stop the controller (safety state bad_plan).
    nearest_reach: true
    # Late touch-down (ldog_control/touchdown.py, docs/method.md): a planned stance foot still
    # unloaded touchdown_grace_time (s) after its planned touch-down is left out of the contact
    # set and searches down at touchdown_search_speed (m/s, at most touchdown_max_depth m below
    # its foothold) while the plan's clock slows to a halt over touchdown_ramp_time (s); after
    # touchdown_max_wait (s) the plan goes on without it. false: the plan's timing as planned.
    touchdown_wait: false
    touchdown_grace_time: 0.02
    touchdown_search_speed: 0.05
    touchdown_max_depth: 0.08
    touchdown_max_wait: 1.5
    touchdown_ramp_time: 0.2
    # Stumble reflex (ldog_control/foot_targets.py): a swing foot struck from the front is
    # lifted higher, carried forward and lowered again while the plan waits.
    stumble_reflex: false
    # Seconds over which a new plan's body heading is entered from the yaw the robot stands
    # in (quintic, ldog_control/heading_blend.py); 0 = the plan's heading at once.
    heading_blend_time: 0.5
