# Paper section 4.2, case 1 (Fig. 8): UR5 joint 3 tracking a sine over the same 1 rad range as the
# square wave (peak to peak; the paper gives "amplitude 57.29 deg" for both), no disturbance.
name: paper-nominal-sine
robot: ur5
joint: elbow_joint
home: [0.0, -1.5708, 0.0, 0.0, 0.0, 0.0]
duration_s: 8.0
reference: {kind: sine, amplitude_rad: 0.5, period_s: 4.0}
actuator: two_mass
friction: {feedforward_fraction: 0.9}
noise: {position_snr_db: 124, velocity_snr_db: 74, seed: 0}
metrics: {steady_after_s: 1.0}
