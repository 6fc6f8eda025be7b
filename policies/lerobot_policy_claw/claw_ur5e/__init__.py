"""`--robot.type=claw_ur5e`: the real UR5e (ur_rtde) or its MuJoCo stand-in (`--robot.backend=sim`).

Only the config is imported here: every lerobot CLI imports the plugin at start-up, and LeRobot finds
the `ClawUR5e` class in `claw_ur5e.py` beside `config_claw_ur5e.py` when it builds the robot.
"""
