# Ours: every margin of each controller's gains (`gaintune robustness`) on the nominal
# square wave and the disturbance step, and their sensitivity to each tuned gain at
# x0.5, x0.8, x1.25 and x2 (the paper's claim 3: DOSMC "insensitive to control
# parameters"). The observer bandwidth wo, fixed in the nominal study, is not scaled.
name: paper-robust-robustness
case: robustness
gains_from: nominal
scenarios:
  - ../scenarios/paper_nominal_square.yaml
  - ../scenarios/paper_disturbance_step.yaml
controllers: [pid, smc, ladrc, dosmc]
search_space:   # as in the nominal study: the sensitivity scales only the tuned gains
  ladrc: {wo: {fixed: 266.6666667}}
  dosmc: {wo: {fixed: 200.0}}
