# The elbow of the arm as its URDF describes it: the model before calibration. URDF
# limits: 20 Nm, 4 rad/s, +-2.5 rad; no friction declared for this joint.
name: elbow
robot: {urdf: ../arm.urdf}
joint: elbow
home: [0.4, 0.0]          # shoulder held at 0.4 rad
duration_s: 1.5
reference: {kind: step, amplitude_rad: 0.3, start_s: 0.1}
friction: {feedforward_fraction: 0.0}   # the robot's PID has no friction feedforward
payload: null
external_disturbance: null
