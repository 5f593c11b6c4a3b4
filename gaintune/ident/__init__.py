"""A plant calibrated from the robot's own logs: excitation plans (`excitation`), logs
(`log`) and the output-error fit of the plant's parameters (`fit`). Above `sim`, beside
`tuner`: gaintune -> ident -> sim."""

# the controller a robot's log ran under unless the user says otherwise: its PID
ROBOT_CONTROLLER = "pid"
