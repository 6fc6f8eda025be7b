"""Table 2 of `claw-paper-eval`: visual planning with MPC-CEM."""
