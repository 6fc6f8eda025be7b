"""`claw-plan`: visual planning with MPC-CEM through a CLAW world model (cli, MPC pieces)."""
