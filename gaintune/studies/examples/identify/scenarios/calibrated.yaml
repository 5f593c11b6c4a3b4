name: elbow
robot:
  urdf: ../arm.urdf
  root_joint: fixed
joint: elbow
home:
- 0.4
- 0.0
duration_s: 1.5
control_delay_steps: 2
reference:
  kind: step
  amplitude_rad: 0.3
  start_s: 0.1
  offset_rad: 0.0
friction:
  coulomb_nm: 0.9000002682964443
  viscous_nm_s: 0.34999938385797913
  feedforward_fraction: 0.0
payload:
  mass_kg: 0.5999999291086591
  t_s: 0.0
  frame: tool0
inertia_scale: 1.399999734755486
calibration:
  log: ../log.csv
  samples: 6000
  matched: angle
  rms_residual_rad: 3.842992347336066e-08
  rms_residual_nm: null
  r_squared: 0.9999999999718985
  fitted:
    coulomb:
      value: 0.9000002682964443
      ci95_low: 0.8999998771330547
      ci95_high: 0.900000659459834
      unit: Nm
    viscous:
      value: 0.34999938385797913
      ci95_low: 0.34999829924980697
      ci95_high: 0.3500004684661513
      unit: Nm s/rad
    inertia_scale:
      value: 1.399999734755486
      ci95_low: 1.3999984846280564
      ci95_high: 1.4000009848840318
      unit: ''
    payload_mass:
      value: 0.5999999291086591
      ci95_low: 0.599999824704323
      ci95_high: 0.6000000335129952
      unit: kg
    delay:
      value: 2.0
      ci95_low: 2.0
      ci95_high: 2.0
      unit: steps
  fit_samples: 4500
  whiteness_lags: 20
  ljung_box_q: 17.81321313939662
  ljung_box_p: 0.5997113578498662
  interval_bandwidth_samples: 1
  checks:
    r_squared:
      figure: 0.9999999999718985
      threshold: 0.9
      passed: true
    whiteness:
      figure: 0.003975906111404019
      threshold: 0.5
      passed: true
    validation:
      figure: 0.9867032428019669
      threshold: 1.5
      passed: true
  forced: []
