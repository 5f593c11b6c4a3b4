# A quick study for the README and `make demo`: the paper's nominal step and its
# disturbance step, a small swarm. All four controllers tune in well under a minute.
# A light chattering weight (torque total variation per second) keeps the gains
# deployable: without it PSO drives SMC and DOSMC to a +-30 Nm bang-bang at 1 kHz.
# The constraint asks every controller to survive two control periods (2 ms) of extra
# delay, which a real 1 kHz loop (bus, computation) commonly has: without it PSO's PID
# goes into a +-30 Nm limit cycle at the first period of delay.
name: quick
scenarios:
  - file: ../scenarios/paper_nominal_square.yaml
    set: {name: nominal-step, duration_s: 3.0}
  - ../scenarios/paper_disturbance_step.yaml
controllers: [pid, smc, ladrc, dosmc]
optimizer:
  name: pso
  particles: 24
  iterations: 20
  options: {c1: 0.5, c2: 0.3, w: 0.9, topology: star}
objective:
  weights: {rise_time: 1.0, overshoot: 1.0, steady_state_error: 1.0, chattering: 0.1}
  aggregate: mean
constraints:
  delay_margin_steps: {min: 2}
seed: 1
search_space:
  ladrc: {wo: {fixed: 266.6666667}}   # the paper's first ESO gain, 3 wo = 800
  dosmc: {wo: {fixed: 200.0}}         # the paper's first GPIO gain, 4 wo = 800
