# The PID the robot runs today, hand-tuned: the log was recorded with it.
controller: pid
gains: {kp: 300.0, ki: 100.0, kd: 20.0}
