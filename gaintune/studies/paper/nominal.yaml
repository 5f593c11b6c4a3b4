# Paper case 1 (section 4.2, Table 1, Fig. 7-8): all four controllers tuned by PSO with
# the same objective on the nominal square wave and sine; the first observer gain of the
# ESO and of the GPIO fixed at 800, as in the paper.
name: paper-nominal
case: nominal
scenarios:
  - ../scenarios/paper_nominal_square.yaml
  - ../scenarios/paper_nominal_sine.yaml
controllers: [pid, smc, ladrc, dosmc]
optimizer:
  name: pso
  particles: 30
  iterations: 50
  options: {c1: 0.5, c2: 0.3, w: 0.9, topology: star}
objective:
  weights: {rise_time: 1.0, overshoot: 1.0, steady_state_error: 1.0, chattering: 0.1}
  aggregate: mean
seed: 1
search_space:
  ladrc: {wo: {fixed: 266.6666667}}
  dosmc: {wo: {fixed: 200.0}}
