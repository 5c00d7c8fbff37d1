"""Shared core of the ldog stack (no rclpy): the robot model, rotations and planar geometry,
quintic splines, the task-space target, the walk plan as data and its message, the terrain
courses. The simulator, the planner and the controller import it; it imports none of them."""
