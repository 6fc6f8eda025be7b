"""claw_sim: the MuJoCo UR5e duck tabletop of the CLAW paper's real-robot experiment (docs/reference/sim.md).

Kept light on purpose: `claw_sim.env_config` is imported by every lerobot CLI, and importing the
package must not pull in MuJoCo. Use `claw_sim.env.ClawTabletopEnv`, `claw_sim.teleop`, `claw-sim-record`.
"""

import os

# MuJoCo picks its GL backend once, at import, from MUJOCO_GL (default glfw, which needs a display).
# Without a display the only backend that works is headless EGL, so choose it unless the user did.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
