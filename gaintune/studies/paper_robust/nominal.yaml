# The paper's case 1 under robust tuning: the same scenarios, optimiser, budget, objective
# and seed as studies/paper/nominal.yaml, plus what any deployable 1 kHz loop needs:
# - two control periods (2 ms) of extra delay survived (`delay_margin_steps`): a real
#   loop has one or two (bus, computation), and "survived" is the README's definition
#   (no divergence, saturation and torque variation within stated factors of the
#   nominal run, max steady error within 1 deg or twice the nominal);
# - at most 30 % of any scenario at the torque limit (`saturated_fraction`): the square
#   wave's 1 rad step is torque-limited for 25-29 % of its 6 s whatever the gains (the
#   paper's tuned runs), so this allows that rise and forbids a loop that lives at the
#   limit.
# Measured, not tuned to produce the paper's ordering (README, "Results").
name: paper-robust-nominal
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
constraints:
  delay_margin_steps: {min: 2}
  saturated_fraction: {max: 0.30}
seed: 1
search_space:
  ladrc: {wo: {fixed: 266.6666667}}
  dosmc: {wo: {fixed: 200.0}}
