# Paper case 2 (section 4.2, Fig. 9): the gains tuned in the nominal case, kept, under the
# total disturbance d1 + d2 + d3 (external torque eq. (28) from 1 s, a 2 kg payload from
# 2 s, no friction feedforward). Paper's steady-state max tracking error of joint 3:
# PID 1.43 deg, LADRC 0.65 deg, SMC 0.054 deg, DOSMC 0.011 deg.
name: paper-disturbance
case: disturbance
gains_from: nominal
scenarios:
  - ../scenarios/paper_disturbance_step.yaml
  - ../scenarios/paper_disturbance_sine.yaml
controllers: [pid, smc, ladrc, dosmc]
