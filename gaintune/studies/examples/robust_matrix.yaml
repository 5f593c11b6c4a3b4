# A robust study sized for a cluster (README, "One job on many machines"): the paper's
# disturbance step drawn 64 times over inertia error, payload, Coulomb friction,
# actuator gain and noise realisation, with the delay-margin constraint of the quick
# study. One iteration of 30 candidates is 30 x 64 closed loops of 4 s, each checked
# at one and two periods of extra delay: 5,760 runs, 23 M control steps.
name: robust-matrix
scenarios:
  - file: ../scenarios/paper_disturbance_step.yaml
    vary:
      inertia_mismatch: {low: 0.5, high: 2.0}
      payload.mass_kg: {low: 0.0, high: 3.0}
      friction.coulomb_nm: {low: 1.0, high: 4.0}
      actuator_gain: {low: 0.8, high: 1.2}
      noise.seed: [0, 1, 2, 3, 4, 5, 6, 7]
      sample: 64
controllers: [pid, smc, ladrc, dosmc]
optimizer:
  name: pso
  particles: 30
  iterations: 20
  options: {c1: 0.5, c2: 0.3, w: 0.9, topology: star}
objective:
  weights: {rise_time: 1.0, overshoot: 1.0, steady_state_error: 1.0, chattering: 0.1}
  aggregate: cvar
  cvar_fraction: 0.2
constraints:
  delay_margin_steps: {min: 2}
seed: 7
