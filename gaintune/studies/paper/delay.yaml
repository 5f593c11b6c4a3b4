# Not one of the paper's cases: a robustness check of ours. The disturbance step of case 2
# with the gains of the nominal case, and 0 to 5 control periods (1 ms each) between the
# torque a controller computes and the one its actuator receives (computation, bus). The
# controllers do not know of the delay. Tells how much margin the tuned gains leave.
name: paper-delay
case: delay
gains_from: nominal
scenarios:
  - ../scenarios/paper_disturbance_step.yaml
controllers: [pid, smc, ladrc, dosmc]
sweep:
  field: control_delay_steps
  values: [0, 1, 2, 3, 5]
