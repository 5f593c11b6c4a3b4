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
  coulomb_nm: 0.9000002654569056
  viscous_nm_s: 0.34999952591313255
  feedforward_fraction: 0.0
payload:
  mass_kg: 0.5999999380950924
  t_s: 0.0
  frame: tool0
inertia_scale: 1.3999999296057037
calibration:
  log: ../log.csv
  samples: 6000
  matched: angle
  rms_residual_rad: 3.8434894092331434e-08
  rms_residual_nm: null
  r_squared: 0.9999999999718913
  fitted:
    coulomb:
      value: 0.9000002654569056
      ci95_low: 0.8999999278367455
      ci95_high: 0.9000006030770656
      unit: Nm
    viscous:
      value: 0.34999952591313255
      ci95_low: 0.34999882701297785
      ci95_high: 0.35000022481328724
      unit: Nm s/rad
    inertia_scale:
      value: 1.3999999296057037
      ci95_low: 1.399998937974517
      ci95_high: 1.4000009212375932
      unit: ''
    payload_mass:
      value: 0.5999999380950924
      ci95_low: 0.5999998349161912
      ci95_high: 0.6000000412739935
      unit: kg
    delay:
      value: 2.0
      ci95_low: 2.0
      ci95_high: 2.0
      unit: steps
