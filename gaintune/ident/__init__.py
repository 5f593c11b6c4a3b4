"""A plant calibrated from the robot's own logs: excitation plans (`excitation`, and
`rosbag_plan` for a trajectory controller), logs (`log` for CSV, `rosbag_log` for
rosbag2, both through `log.read_log`) and the fits of the plant's parameters (`fit`,
output error; `regression`, inverse dynamics). Above `sim`, beside `tuner`:
gaintune -> ident -> sim."""

# the controller a robot's log ran under unless the user says otherwise: its PID
ROBOT_CONTROLLER = "pid"
