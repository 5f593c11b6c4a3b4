# Paper Fig. 7: a square wave on every joint of the arm, full multibody dynamics (arm mode).
# Metrics and plots cover every joint; `joint` names the one reported first (joint 3).
name: paper-arm-square
robot: ur5
mode: arm
joint: elbow_joint
home: [0.0, -1.5708, 0.0, -1.5708, 0.0, 0.0]
duration_s: 4.0
reference: {kind: square, amplitude_rad: 0.5, offset_rad: -0.25, period_s: 4.0}
actuator: two_mass
friction: {feedforward_fraction: 0.9}
noise: {position_snr_db: 124, velocity_snr_db: 74, seed: 0}
