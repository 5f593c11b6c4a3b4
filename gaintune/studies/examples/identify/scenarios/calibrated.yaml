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
  coulomb_nm: 0.9000002669606623
  viscous_nm_s: 0.34999952343160473
  feedforward_fraction: 0.0
payload:
  mass_kg: 0.5999999402301136
  t_s: 0.0
  frame: tool0
inertia_scale: 1.3999999172671598
calibration:
  log: ../log.csv
  samples: 6000
  matched: angle
  rms_residual_rad: 3.8442470586598306e-08
  rms_residual_nm: null
  r_squared: 0.999999999972358
  fitted:
    coulomb:
      value: 0.9000002669606623
      ci95_low: 0.8999999300990191
      ci95_high: 0.9000006038223054
      unit: Nm
    viscous:
      value: 0.34999952343160473
      ci95_low: 0.3499988288267504
      ci95_high: 0.3500002180364591
      unit: Nm s/rad
    inertia_scale:
      value: 1.3999999172671598
      ci95_low: 1.3999989231472942
      ci95_high: 1.4000009113877305
      unit: ''
    payload_mass:
      value: 0.5999999402301136
      ci95_low: 0.5999998370356394
      ci95_high: 0.6000000434245878
      unit: kg
    delay:
      value: 2.0
      ci95_low: 2.0
      ci95_high: 2.0
      unit: steps
