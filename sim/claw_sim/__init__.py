"""claw_sim: the MuJoCo UR5e duck tabletop of the CLAW paper's real-robot experiment (docs/sim.md).

Kept empty on purpose: `claw_sim.env_config` is imported by every lerobot CLI, and importing the
package must not pull in MuJoCo. Use `claw_sim.env.ClawTabletopEnv`, `claw_sim.teleop`, `claw-sim-record`.
"""
