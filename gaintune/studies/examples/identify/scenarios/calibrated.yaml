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
  coulomb_nm: 0.9000002644167868
  viscous_nm_s: 0.3499993884313234
  feedforward_fraction: 0.0
payload:
  mass_kg: 0.599999930021703
  t_s: 0.0
  frame: tool0
inertia_scale: 1.3999996964551586
calibration:
  log: ../log.csv
  samples: 6000
  matched: angle
  rms_residual_rad: 3.843395656237336e-08
  rms_residual_nm: null
  r_squared: 0.9999999999723702
  fitted:
    coulomb:
      value: 0.9000002644167868
      ci95_low: 0.899999875247301
      ci95_high: 0.9000006535862726
      unit: Nm
    viscous:
      value: 0.3499993884313234
      ci95_low: 0.34999831794104463
      ci95_high: 0.3500004589216021
      unit: Nm s/rad
    inertia_scale:
      value: 1.3999996964551586
      ci95_low: 1.39999842700177
      ci95_high: 1.4000009659096986
      unit: ''
    payload_mass:
      value: 0.599999930021703
      ci95_low: 0.5999998255692212
      ci95_high: 0.600000034474185
      unit: kg
    delay:
      value: 2.0
      ci95_low: 2.0
      ci95_high: 2.0
      unit: steps
  fit_samples: 4500
  whiteness_lags: 20
  ljung_box_q: 17.990548934744012
  ljung_box_p: 0.5880308596501901
  interval_bandwidth_samples: 1
  checks:
    r_squared:
      figure: 0.9999999999723702
      threshold: 0.9
      passed: true
    whiteness:
      figure: 0.0040197799321395385
      threshold: 0.5
      passed: true
    validation:
      figure: 0.9862547529411952
      threshold: 1.5
      passed: true
  forced: []
