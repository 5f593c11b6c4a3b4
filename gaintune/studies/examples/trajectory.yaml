# Tune control_toolbox's PID (`ros2_pid`, the law a joint_trajectory_controller runs on
# an effort interface) on a trajectory rather than a step: J weighs the RMS error along
# the path and the settling at the goal (`weights.path_error`, `weights.goal_settling`).
# The integral term is off (i: 0), as in the JTC's defaults: a PD with the desired
# velocity in its derivative term. `gaintune export --format ros2_control` of the result
# writes a JTC parameter file with i: 0.
name: trajectory
scenarios:
  - ../scenarios/pan_trajectory.yaml
controllers: [ros2_pid]
optimizer: {name: pso, particles: 12, iterations: 8}
objective:
  weights: {chattering: 0.1}   # torque total variation per second: keeps the gains deployable
constraints: {delay_margin_steps: {min: 2}}
seed: 1
search_space:
  ros2_pid:
    i: {fixed: 0.0}
