# The simulated robot behind log.csv: the plant `gaintune identify` has to find. identify
# never reads this file; the tests compare its result with it.
name: elbow-truth
robot: {urdf: ../arm.urdf}
joint: elbow
home: [0.4, 0.0]
duration_s: 1.5
reference: {kind: step, amplitude_rad: 0.3, start_s: 0.1}
friction: {coulomb_nm: 0.9, viscous_nm_s: 0.35, feedforward_fraction: 0.0}
inertia_scale: 1.4        # the motor's rotor, reflected through the gearbox
payload: {mass_kg: 0.6, t_s: 0.0, frame: tool0}   # a gripper
control_delay_steps: 2    # the bus: 2 ms
external_disturbance: null
