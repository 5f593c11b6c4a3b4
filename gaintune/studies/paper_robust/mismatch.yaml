# Paper case 3 (section 4.2, Fig. 10): the controllers' nominal inertia estimate, b0 = 1/D,
# scaled from 0.1x to 10x under the disturbance of case 2, gains from the nominal case.
# Paper: DOSMC's max tracking error varies by about 0.1 deg over the sweep, LADRC's by
# about 4.5 deg.
name: paper-robust-mismatch
case: mismatch
gains_from: nominal
scenarios:
  - ../scenarios/paper_disturbance_step.yaml
controllers: [ladrc, dosmc]
sweep:
  field: inertia_mismatch
  values: [0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0]
