"""Teleoperators of `claw_ur5e` (`--teleop.type=claw_spacemouse | claw_keyboard | claw_replay`).

Only the configs are imported here; LeRobot builds the devices from `claw_ur5e_teleop.py` beside
`config_claw_ur5e_teleop.py`. Each emits exactly the robot's end-effector action keys.
"""
