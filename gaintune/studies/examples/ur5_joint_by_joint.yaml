# Every joint of a UR5 its own PID gains, tuned joint by joint (`strategy:
# joint_by_joint`): the shoulder pan first, the last wrist joint last, each with the
# others holding their gains so far (tuned before it, defaults after it). The arm starts
# stretched out horizontally, so each joint's step works against gravity with the rest
# of the arm moving. The best-gain YAML has one gain block per joint (and so does the
# ros2_control export of ros2_pid gains: `--controller ros2_pid`).
# `benchmarks/time_to_tune.py` times it.
name: ur5-joint-by-joint
scenarios:
  - name: ur5-step
    mode: arm
    home: [0.0, -1.5708, 0.0, -1.5708, 0.0, 0.0]
    duration_s: 1.0
    reference: {kind: step, amplitude_rad: 0.2, start_s: 0.05}
    payload: null
    external_disturbance: null
controllers: [pid]
strategy: joint_by_joint
optimizer: {name: pso, particles: 30, iterations: 50}
# margins in arm mode take about half a minute per joint: measure them with
# `gaintune robustness` on the gains you deploy
robustness: false
seed: 1
