# A move as a joint_trajectory_controller follows it: UR5's base joint (a vertical axis,
# no gravity torque) from 0 to 1 rad in 1 s through a waypoint at 0.5 s, with velocities
# and accelerations at every waypoint (the JTC's quintic spline), then held at the goal.
name: pan-quintic
robot: ur5
joint: shoulder_pan_joint
duration_s: 2.0
reference:
  kind: trajectory
  waypoints:
    - {time_s: 0.0, position_rad: 0.0, velocity_rad_s: 0.0, acceleration_rad_s2: 0.0}
    - {time_s: 0.5, position_rad: 0.5, velocity_rad_s: 1.5, acceleration_rad_s2: 0.0}
    - {time_s: 1.0, position_rad: 1.0, velocity_rad_s: 0.0, acceleration_rad_s2: 0.0}
  goal_tolerance_rad: 0.002   # the JTC's goal tolerance, exported as constraints.goal
friction: {feedforward_fraction: 0.0}   # control_toolbox's PID has no friction feedforward
