# Terrain courses, by name. Course frame = world frame: the robot starts near x = 0
# facing +x; `goal_x` is where a walk on the course ends. Heights in metres.
# Primitive kinds: box (centre x y, size sx sy, top height, bottom default floor),
# log (a cylinder along y: x, radius, top height, y span), field (a generated height
# field: rocks or round_rocks). `floor` is the height of the infinite ground plane.
extent: {x_min: -0.6, x_max: 2.6, y_min: -0.6, y_max: 0.6}
courses:
  flat:
    floor: 0.0
    goal_x: 1.2
    primitives: []
  steps:
    # two 5 cm steps up to a 10 cm platform, then down again
    floor: 0.0
    goal_x: 1.7
    primitives:
      - {kind: box, x: 0.70, y: 0.0, sx: 0.30, sy: 1.2, top: 0.05}
      - {kind: box, x: 1.15, y: 0.0, sx: 0.60, sy: 1.2, top: 0.10}
      - {kind: box, x: 1.60, y: 0.0, sx: 0.30, sy: 1.2, top: 0.05}
  gap:
    # a 16 cm gap between two platforms, 20 cm deep
    floor: -0.20
    goal_x: 1.4
    primitives:
      - {kind: box, x: -0.05, y: 0.0, sx: 1.10, sy: 1.2, top: 0.0}
      - {kind: box, x: 1.64, y: 0.0, sx: 1.96, sy: 1.2, top: 0.0}
  slope:
    # up a 10 degree ramp (field with a linear profile), a plateau, and down
    floor: 0.0
    goal_x: 1.8
    primitives:
      - {kind: field, generator: ramp, x_start: 0.45, x_top: 0.90, x_end: 1.35, x_down: 1.80, top: 0.079}
  barrier:
    # a 6 cm high, 4 cm thick barrier across the path
    floor: 0.0
    goal_x: 1.2
    primitives:
      - {kind: box, x: 0.60, y: 0.0, sx: 0.04, sy: 1.2, top: 0.06}
  rocks:
    # rough rocks: slabs 3 to 5 cm high with 2.5 cm wide cracks down to the floor
    floor: 0.0
    goal_x: 1.6
    primitives:
      - {kind: field, generator: rocks, x_start: 0.35, x_end: 1.55, amplitude: 0.02, cell: 0.08,
         crack_width: 0.025, crack_depth: 0.03, seed: 7}
  round_rocks:
    # smooth round boulders (Gaussian bumps) up to 5 cm
    floor: 0.0
    goal_x: 1.6
    primitives:
      - {kind: field, generator: round_rocks, x_start: 0.35, x_end: 1.55, amplitude: 0.05, radius: 0.06,
         count: 40, seed: 11}
  logs:
    # three logs across the path, 3 to 4 cm high
    floor: 0.0
    goal_x: 1.6
    primitives:
      - {kind: log, x: 0.50, radius: 0.03, top: 0.03}
      - {kind: log, x: 0.85, radius: 0.035, top: 0.035}
      - {kind: log, x: 1.20, radius: 0.04, top: 0.04}
# Unperceived test obstacle (paper Sec. V): a box in the physics world only.
obstacle_footprint: {sx: 0.05, sy: 0.10}
field_resolution: 0.01
