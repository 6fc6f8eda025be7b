"""LeRobot plugin for CLAW: policy types `claw`, `claw_act` and `claw_latent_bc`, the `claw_ur5` simulated env,
and the real arm: robot `claw_ur5e` with teleoperators `claw_spacemouse`, `claw_keyboard`, `claw_replay`.

Every `lerobot-*` CLI imports this package at start-up (distribution-name discovery), so it imports
only the configuration modules: registering the types must not pull in model or simulator code.
"""

from claw_sim import env_config  # noqa: F401  (registers --env.type=claw_ur5)
from lerobot_policy_claw.claw import configuration_claw  # noqa: F401  (registers claw)
from lerobot_policy_claw.claw_act import configuration_claw_act  # noqa: F401  (registers claw_act)
from lerobot_policy_claw.claw_act.cli_checks import check_policy_path_overrides
from lerobot_policy_claw.claw_latent_bc import configuration_claw_latent_bc  # noqa: F401  (registers claw_latent_bc)
from lerobot_policy_claw.claw_ur5e import config_claw_ur5e  # noqa: F401  (registers --robot.type=claw_ur5e)
from lerobot_policy_claw.claw_ur5e_teleop import config_claw_ur5e_teleop  # noqa: F401  (the teleoperators)

# Before LeRobot's parser: `--policy.path=<act or claw checkpoint> --policy.stage=...` gets the
# claw_act message instead of argparse's "unrecognized arguments: --stage" (see cli_checks).
check_policy_path_overrides()
