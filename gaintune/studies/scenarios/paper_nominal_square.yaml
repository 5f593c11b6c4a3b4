# Paper section 4.2, case 1 (Table 1, Fig. 8): UR5 joint 3, square wave of 1 rad (57.29 deg)
# between -0.5 and +0.5 rad about the vertical forearm (gravity stays within the torque budget),
# no disturbance, 90 % friction feedforward, two-mass actuator, measured noise levels.
name: paper-nominal-square
robot: ur5
joint: elbow_joint
home: [0.0, -1.5708, 0.0, 0.0, 0.0, 0.0]   # upper arm and forearm vertical
duration_s: 6.0
control_rate_hz: 1000
physics_substeps: 1
reference: {kind: square, amplitude_rad: 1.0, offset_rad: -0.5, period_s: 6.0}
actuator: two_mass
friction: {feedforward_fraction: 0.9}
noise: {position_snr_db: 124, velocity_snr_db: 74, seed: 0}
