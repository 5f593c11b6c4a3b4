# The paper's case 2 with the robustly tuned gains, under both readings of where the
# 30 Nm rating applies: on the command, as in studies/paper (eq. (26) then passes 0.625
# of it to the link, and the sine is infeasible for any gains), and at the link (the
# command may reach 30 / 0.625 = 48 Nm).
name: paper-robust-disturbance
case: disturbance
gains_from: nominal
scenarios:
  - ../scenarios/paper_disturbance_step.yaml
  - ../scenarios/paper_disturbance_sine.yaml
  - file: ../scenarios/paper_disturbance_step.yaml
    set: {name: paper-disturbance-step-link-limit, torque_limit_at: link}
  - file: ../scenarios/paper_disturbance_sine.yaml
    set: {name: paper-disturbance-sine-link-limit, torque_limit_at: link}
controllers: [pid, smc, ladrc, dosmc]
