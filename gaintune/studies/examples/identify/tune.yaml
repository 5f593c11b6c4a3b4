# Step 4 of the worked example (README, "From a log to deployed gains"): tune the elbow's
# ros2_pid (control_toolbox's PID, the law ros2_control runs) on the plant identified
# from the robot's log. scenarios/calibrated.yaml is what `gaintune identify` wrote from
# log.csv (a test re-runs it and compares).
name: identify-elbow
scenarios:
  - scenarios/calibrated.yaml
  - file: scenarios/calibrated.yaml
    set: {name: elbow-down, reference: {kind: step, amplitude_rad: -0.3, start_s: 0.1}}
controllers: [ros2_pid]
optimizer: {name: pso, particles: 20, iterations: 30}
constraints: {delay_margin_steps: {min: 2}}
seed: 1
search_space:
  # the integral clamp inside the elbow's URDF effort limit, 20 Nm (ros2_pid's default,
  # 30 Nm, would act as 20 and export as 20; written here, the gains file says so too)
  ros2_pid:
    i_clamp_max: {fixed: 20.0}
    i_clamp_min: {fixed: -20.0}
