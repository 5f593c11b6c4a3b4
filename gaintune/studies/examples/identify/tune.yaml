# Step 4 of the worked example (README, "From a log to deployed gains"): tune the elbow's
# PID on the plant identified from the robot's log. scenarios/calibrated.yaml is what
# `gaintune identify` wrote from log.csv (a test re-runs it and compares).
name: identify-elbow
scenarios:
  - scenarios/calibrated.yaml
  - file: scenarios/calibrated.yaml
    set: {name: elbow-down, reference: {kind: step, amplitude_rad: -0.3, start_s: 0.1}}
controllers: [pid]
optimizer: {name: pso, particles: 20, iterations: 30}
constraints: {delay_margin_steps: {min: 2}}
seed: 1
