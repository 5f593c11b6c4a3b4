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
  coulomb_nm: 0.9000002662734491
  viscous_nm_s: 0.34999953083230945
  feedforward_fraction: 0.0
payload:
  mass_kg: 0.5999999395954901
  t_s: 0.0
  frame: tool0
inertia_scale: 1.3999999216395722
calibration:
  log: ../log.csv
  samples: 6000
  matched: angle
  rms_residual_rad: 3.8434840996369126e-08
  rms_residual_nm: null
  r_squared: 0.9999999999723698
  fitted:
    coulomb:
      value: 0.9000002662734491
      ci95_low: 0.8999999294745032
      ci95_high: 0.9000006030723949
      unit: Nm
    viscous:
      value: 0.34999953083230945
      ci95_low: 0.3499988363146645
      ci95_high: 0.35000022534995434
      unit: Nm s/rad
    inertia_scale:
      value: 1.3999999216395722
      ci95_low: 1.399998927718867
      ci95_high: 1.4000009155609827
      unit: ''
    payload_mass:
      value: 0.5999999395954901
      ci95_low: 0.5999998364206027
      ci95_high: 0.6000000427703776
      unit: kg
    delay:
      value: 2.0
      ci95_low: 2.0
      ci95_high: 2.0
      unit: steps
