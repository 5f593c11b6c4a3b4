# The paper's case 2 (see studies/paper/disturbance.yaml) with the delay-margin gains.
name: paper-delay-margin-disturbance
case: disturbance
gains_from: nominal
scenarios:
  - ../scenarios/paper_disturbance_step.yaml
  - ../scenarios/paper_disturbance_sine.yaml
controllers: [pid, smc, ladrc, dosmc]
