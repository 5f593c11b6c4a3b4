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
  coulomb_nm: 0.9000002696103081
  viscous_nm_s: 0.34999937858433294
  feedforward_fraction: 0.0
payload:
  mass_kg: 0.599999931421447
  t_s: 0.0
  frame: tool0
inertia_scale: 1.3999998046335576
calibration:
  log: ../log.csv
  samples: 6000
  matched: angle
  rms_residual_rad: 3.843640141184819e-08
  rms_residual_nm: null
  r_squared: 0.999999999972365
  fitted:
    coulomb:
      value: 0.9000002696103081
      ci95_low: 0.8999998791380919
      ci95_high: 0.9000006600825243
      unit: Nm
    viscous:
      value: 0.34999937858433294
      ci95_low: 0.34999830060215703
      ci95_high: 0.3500004565665088
      unit: Nm s/rad
    inertia_scale:
      value: 1.3999998046335576
      ci95_low: 1.3999985295836928
      ci95_high: 1.4000010796845836
      unit: ''
    payload_mass:
      value: 0.599999931421447
      ci95_low: 0.5999998270939755
      ci95_high: 0.6000000357489186
      unit: kg
    delay:
      value: 2.0
      ci95_low: 2.0
      ci95_high: 2.0
      unit: steps
  fit_samples: 4500
  whiteness_lags: 20
  ljung_box_q: 17.981231615340953
  ljung_box_p: 0.5886446625808903
  interval_bandwidth_samples: 1
  checks:
    r_squared:
      figure: 0.999999999972365
      threshold: 0.9
      passed: true
    whiteness:
      figure: 0.004021883486329057
      threshold: 0.5
      passed: true
    validation:
      figure: 0.9863763864455157
      threshold: 1.5
      passed: true
  forced: []
