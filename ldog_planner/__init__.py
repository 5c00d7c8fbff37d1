"""ldog planner core (no rclpy): footholds, line-based COG planner, swing splines, plans.

Paper: Buchli et al., "Compliant quadruped locomotion over rough terrain", Sec. IV.
Entry point: :func:`ldog_planner.plan.make_plan`.
"""
