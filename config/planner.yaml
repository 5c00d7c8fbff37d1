# Defaults of the ldog planner (ldog_planner/*, paper Sec. IV). SI units: m, s, rad.
# Every key but the node's own (first block) maps to a field of FootholdParams,
# CogParams, SwingParams or BodyParams (PlannerParams.from_params rejects unknown keys).
ldog_planner:
  ros__parameters:
    # --- the ldog_planner node itself (ldog_planner/node.py) ---
    goal_x: 1.2             # goal in the course frame (m); a PoseStamped on /ldog/goal replaces it
    goal_y: 0.0
    planner: line           # line (the paper's) | polygon (the support-triangle baseline)
    start_delay: 0.5        # plan time 0 is this long after the start state (s of sim time)
    map_file: ""            # a height-map JSON instead of the sim's /ldog/height_map
    # --- COG planner (cog_planner.CogParams, paper Sec. IV.B steps 1-7) ---
    v_x: 0.04               # average desired forward COG velocity (m/s)
    m_s: 0.035              # static stability margin (m); 0.02 (m = 12 mm) left a stance foot
                            # nearly unloaded (1.4 N) in swing and the robot tipped (flat, LG-F/ID)
    g: 0.2                  # velocity gain (s): margin m = max(0, m_s - g|v_x|), |v_y| = |v_x|(1 - g|v_x|/m_s)
    body_height: 0.16       # body origin above the mean ground under the feet (m), as robot.yaml
    min_swing_time: 0.35    # shortest single swing (s); the swing spline segment is stretched to 2x this
    transfer_factor: 2.0    # start/stop segments (and baseline transfers) take factor * distance / v_x
    min_transfer_time: 0.3  # shortest start/stop/transfer segment (s)
    max_zmp_shift: 0.01     # a COG segment whose acceleration moves the zero-moment point (a h / g) farther
                            # than this (m) is stretched in time (cog_planner "Dynamic bound")
    pair_mode: paper        # paper (steps 1-7, adapted where step 7 fails) | deep (every swing keeps the
                            # double support triangle's inradius, the baseline's margin; slower walk)
    # --- body pose (body_pose.BodyParams): attitude and height follow the footholds ---
    attitude_gain: 1.0      # body pitch/roll = gain * slope angles of the plane through the four feet
    max_pitch: 0.4          # pitch limit (rad)
    max_roll: 0.1           # roll limit (rad): one raised foot should not roll the body much
    height_reach_fraction: 0.97  # body low enough that every stance leg's extension is within this fraction
                                 # of the leg (docs/method.md, Planner: 0.95 and 0.97 measured)
    min_body_height: 0.09   # body origin at least this high above the ground under it (m)
    # --- footholds (footholds.FootholdParams, method 4.1) ---
    step_length: 0.08       # nominal step length L of every foot per 4-step cycle (m)
    search_half_length: 0.16  # candidate window around the nominal target, along the heading (m):
                              # reaches a 16 cm gap's far side from a nominal target inside it
    search_half_width: 0.025  # ... and sideways (m)
    candidate_spacing: 0.005  # candidate grid spacing (m)
    patch_radius: 0.012     # foot support patch for the roughness test (m)
    max_slope: 0.45         # steepest admissible local slope (rad)
    max_patch_range: 0.012  # largest height range inside the patch (m): rough cells and cracks
    edge_height: 0.012      # a height jump above this between neighbouring cells is an edge (m)
    min_edge_distance: 0.02 # admissible footholds are at least this far from an edge or unknown cell (m)
    edge_preferred: 0.04    # closer than this to an edge costs w_edge per metre (m)
    max_height_diff: 0.09   # foothold height within this of the other stance feet (m)
    reach_min_fraction: 0.4   # leg extension range (hip-pitch joint to foot, at the hip roll that places
    reach_max_fraction: 1.0   # the foot: planner kinematics), as fractions of the leg length
    final_fraction: 0.5     # within this many step lengths of the goal the feet square up
    max_steps: 400          # give up (PlanningError) after this many steps
    w_slope: 0.02           # cost per rad of slope
    w_roughness: 2.0        # cost per m of patch height range
    w_edge: 1.0             # cost per m closer than edge_preferred to an edge
    w_nominal: 40.0         # cost per m^2 of distance from the nominal target
    w_step: 10.0            # cost per m^2 of step-length deviation from step_length
    # --- swing (swing.SwingParams, paper Sec. IV.B "swing leg trajectory") ---
    clearance: 0.025        # foot sphere bottom above the terrain's convex hull (m)
    lift_fraction: 0.3      # share of the swing time for lifting (and for lowering)
    overlap: 0.3            # share of the lift during which the foot already travels (checked, else 0)
    profile_spacing: 0.005  # terrain profile sampling along the swing path (m)
    # --- legs (leg_clearance.LegClearanceParams): thighs and lower legs off the perceived terrain ---
    leg_check: true         # re-plan without footholds whose leg meets the terrain in stance, and raise the
                            # swing hull to the leg's shadow (ldog_planner/leg_clearance.py)
    leg_clearance: 0.005    # least clearance of a stance leg over terrain above its ground's plane (m)
    leg_replans: 8          # at most this many re-plans; the last plan that exists is kept
    leg_repair: all         # all: each re-plan bars every touching step's foothold, the plan with the fewest
                            # touching stances is kept | earliest: bars the first touching step's, the plan
                            # touching latest is kept (with leg_replans 60: docs/method.md, not adopted)
    leg_check_footholds: false  # true: the foothold search prefers candidates whose leg keeps leg_clearance
                            # at the estimated touch-down and end of their stance (footholds.StanceLegCheck;
                            # LG-F/ID gains rocks, HG-PD loses slope and logs: docs/method.md, not adopted)
