# Paper section 4.2, Fig. 6: the GPIO loop with PD feedback under measurement noise; the
# paper finds it stable for SNR above 40 dB. GPIO + PD is DOSMC without its switching
# term (xi = 0: tau = D (k c1 e1 + (c1 + k) e2 + q_d'') - D f z3 + ...), gains from the
# nominal case. "Stable": the run does not diverge and its steady-state max error stays
# below stability_bound_deg.
name: paper-robust-noise
case: noise
gains_from: nominal
scenarios:
  - file: ../scenarios/paper_nominal_square.yaml
    set: {name: noise-step, duration_s: 3.0}
controllers: [dosmc]
search_space:
  dosmc: {xi: {fixed: 0.001}}    # the smallest xi the gain declares: no switching
sweep:
  field: noise.position_snr_db
  values: [10, 20, 30, 40, 50, 60, 80, 100, 124]
stability_bound_deg: 1.0
