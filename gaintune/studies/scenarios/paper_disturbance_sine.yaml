# Paper section 4.2, case 2 (Fig. 9c): sine of 0.1 rad at 1 Hz under d1 + d2 + d3.
name: paper-disturbance-sine
robot: ur5
joint: elbow_joint
home: [0.0, -1.5708, 0.0, 0.0, 0.0, 0.0]
duration_s: 4.0
reference: {kind: sine, amplitude_rad: 0.1, period_s: 1.0}
actuator: two_mass
friction: {feedforward_fraction: 0.0}
external_disturbance: {sine_nm: 5.0, triangle_nm: 5.0, offset_nm: 5.0, t0_s: 1.0, t1_s: 1.0}
payload: {mass_kg: 2.0, t_s: 2.0, frame: tool0}
noise: {position_snr_db: 124, velocity_snr_db: 74, seed: 0}
metrics: {steady_after_s: 1.0}
