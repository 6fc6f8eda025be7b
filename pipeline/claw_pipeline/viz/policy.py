"""View 5: a policy rollout in the simulator (`claw_ur5` env) with the predicted actions.

The episode is run by LeRobot's own `lerobot_eval.rollout` (the loop `lerobot-eval` uses, with the
checkpoint's processors and the env's processors), so what is shown is what evaluation measures.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from claw_pipeline.common.views import to_uint8_hwc


def run_policy_episode(policy_path: str | Path, task: str, device: str = "cpu", seed: int = 0,
                       max_steps: int | None = None, env_type: str = "claw_ur5", layout: str | None = None) -> dict:
    """One rollout; returns frames (T+1, H, W, 3) uint8, actions (T, A), rewards (T,), success, camera key.
    `layout` (claw_ur5's wide | table) is passed to the env config; None keeps the env's default."""
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.envs.factory import make_env, make_env_config, make_env_pre_post_processors
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot.scripts.lerobot_eval import rollout

    import lerobot_policy_claw  # noqa: F401  (registers claw_act and claw_ur5)

    env_kwargs = {"task": task, **({"layout": layout} if layout is not None else {})}
    env_cfg = make_env_config(env_type, **env_kwargs)
    if max_steps is not None and hasattr(env_cfg, "episode_length"):
        env_cfg.episode_length = max_steps
    policy_cfg = PreTrainedConfig.from_pretrained(policy_path)
    policy_cfg.pretrained_path = Path(policy_path)
    policy_cfg.device = device
    envs = make_env(env_cfg, n_envs=1, use_async_envs=False)
    env = next(iter(next(iter(envs.values())).values()))
    try:
        policy = make_policy(cfg=policy_cfg, env_cfg=env_cfg)
        policy.eval()
        pre, post = make_pre_post_processors(policy_cfg=policy_cfg, pretrained_path=policy_cfg.pretrained_path,
                                             preprocessor_overrides={"device_processor": {"device": device}})
        env_pre, env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=policy_cfg)
        with torch.no_grad():
            data = rollout(env, policy, env_pre, env_post, pre, post, seeds=[seed], return_observations=True)
    finally:
        env.close()
    done = data["done"][0].numpy()
    length = int(np.argmax(done) + 1) if done.any() else len(done)
    cams = [k for k in data["observation"] if k.startswith("observation.images")]
    if not cams:
        raise ValueError(f"the {env_type} env returned no camera observation (keys {sorted(data['observation'])})")
    return {
        "frames": to_uint8_hwc(data["observation"][cams[0]][0, : length + 1]),
        "actions": data["action"][0, :length].float().numpy(),
        "rewards": data["reward"][0, :length].float().numpy(),
        "success": bool(data["success"][0, :length].any()),
        "camera": cams[0],
        "fps": getattr(env_cfg, "fps", 10),
    }


def log_policy(rec, episode: dict, task: str, policy_path: str | Path, root: str = "policy"):
    """Logs a rollout from `run_policy_episode` on `env_step` / `timestamp`."""
    actions, rewards = episode["actions"], episode["rewards"]
    rec.log(f"{root}/info", rr.TextDocument(
        f"policy {policy_path}\ntask {task}: {len(actions)} steps, success {episode['success']}, "
        f"progress (sum of stage rewards) {float(rewards.sum()):.2f}"), static=True)
    rec.log(f"{root}/action", rr.SeriesLines(names=[f"a{i}" for i in range(actions.shape[-1])]), static=True)
    for t, img in enumerate(episode["frames"]):
        rec.set_time("env_step", sequence=t)
        rec.set_time("timestamp", duration=t / episode["fps"])
        rec.log(f"{root}/camera", rr.Image(img))
        if t < len(actions):
            rec.log(f"{root}/action", rr.Scalars(actions[t]))
            rec.log(f"{root}/reward", rr.Scalars(float(rewards[t])))
    return rrb.Horizontal(
        rrb.Vertical(rrb.Spatial2DView(origin=f"/{root}/camera", name="camera"),
                     rrb.TextDocumentView(origin=f"/{root}/info", name="info"), row_shares=[3, 1]),
        rrb.Vertical(rrb.TimeSeriesView(origin=f"/{root}/action", name="predicted actions"),
                     rrb.TimeSeriesView(origin=f"/{root}/reward", name="reward (stage score)")),
        name="5 policy",
    )
