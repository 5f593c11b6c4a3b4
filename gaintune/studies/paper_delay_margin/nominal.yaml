# A what-if, not the paper's study: case 1 exactly as studies/paper/nominal.yaml (same
# weights, budget, seed and fixed observer gains), except that the gains must also hold
# with one control period (1 ms) between command and actuator, a delay real 1 kHz loops
# commonly have. The README's Results section compares what this does to case 2.
name: paper-delay-margin-nominal
case: nominal
scenarios:
  - ../scenarios/paper_nominal_square.yaml
  - ../scenarios/paper_nominal_sine.yaml
  - file: ../scenarios/paper_nominal_square.yaml
    set: {name: paper-nominal-square-delay-1ms, control_delay_steps: 1}
  - file: ../scenarios/paper_nominal_sine.yaml
    set: {name: paper-nominal-sine-delay-1ms, control_delay_steps: 1}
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
