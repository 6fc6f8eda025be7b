"""The flag sets more than one command's presets use: the UR5 tasks, ACT's CPU sizes and CLAW's CPU
recipe. `claw-demo` and `claw-paper-eval --table=3` both build on them, so they live here and not in
either command."""

# The three UR5 tasks of the paper's Table 3, in its column order, and their column titles.
TASKS = ("push_duck", "cover_duck", "push_and_cover_duck")
TASK_TITLES = {"push_duck": "Push", "cover_duck": "Cover", "push_and_cover_duck": "Push-Cover"}

# ACT shrunk so that a step costs tens of milliseconds on a CPU core: one encoder/VAE layer, width
# 64, chunks of 10. ResNet-18 stays (LeRobot's ACT only takes resnet backbones); that is most of the
# parameters, and fine-tuning freezes it anyway.
TINY_ACT = (
    "--policy.dim_model=64",
    "--policy.dim_feedforward=128",
    "--policy.n_heads=4",
    "--policy.n_encoder_layers=1",
    "--policy.n_decoder_layers=1",
    "--policy.n_vae_encoder_layers=1",
    "--policy.chunk_size=10",
    "--policy.n_action_steps=10",
)

# The cpu presets' ACT: the tiny one cut after ResNet-18's layer2, twice as wide (the width is what
# let scratch learn Cover), channels-last images and a 32-px backbone input (cheaper steps, the same
# learning). Measured in docs/log/2026-12-16-act-scratch.md, docs/log/2026-12-17-claw-act-speed.md
# and docs/log/2026-12-22-act-32px-backbone.md; datasets and env stay at 64 px.
CPU_ACT = (
    "--policy.dim_model=128",
    "--policy.dim_feedforward=512",
    *(a for a in TINY_ACT if not a.startswith(("--policy.dim_model=", "--policy.dim_feedforward="))),
    "--policy.backbone_layer=layer2",
    "--policy.channels_last=true",
    "--policy.backbone_image_size=32",
)

# The options that made the latents carry motion and steer the world model at CPU scale, each a flag
# whose default is the paper's (docs/reference/model.md; measured in
# docs/log/2026-12-16-latent-action-recipe.md).
LATENT_ACTION_RECIPE = (
    "--policy.frame_stride=3",
    "--policy.lam_tokens=fusion",
    "--policy.lam_latent_norm=batch_l2",
    "--policy.wm_action_conditioning=adaln",
    "--policy.diffusion_target=residual",
    "--policy.prediction=v",
    "--policy.lam_shift=2",
)

# CLAW on the UR5 play at CPU scale: the small preset shrunk to 16x16 frames with a short-run
# optimiser, plus the recipe above (docs/log/2026-12-12-model-learning.md,
# docs/log/2026-12-17-probe-gap-act-width.md sections 10-12).
CPU_CLAW_ARGS = (
    "--policy.preset=small", "--policy.image_size=16", "--policy.lam_dim=48", "--policy.lam_depth=2",
    "--policy.wm_dim=64", "--policy.wm_depth=2", "--policy.num_action_tokens=2",
    "--policy.optimizer_lr=2e-3", "--policy.optimizer_betas=[0.9,0.99]",
    "--policy.num_sampling_steps=20", *LATENT_ACTION_RECIPE,
    # The LAM's view is shifted once the world model uses z at all
    # (docs/log/2026-12-16-latent-action-recipe.md).
    "--policy.lam_shift_start_step=500",
)

# The quick presets' CLAW: the small preset shrunk further (every stage runs; what it learns is moot).
QUICK_CLAW_ARGS = (
    "--policy.preset=small", "--policy.lam_dim=32", "--policy.lam_depth=1", "--policy.lam_heads=2",
    "--policy.wm_dim=32", "--policy.wm_depth=2", "--policy.wm_heads=2", "--policy.num_sampling_steps=4",
    "--policy.diagnostics_freq=0", *LATENT_ACTION_RECIPE, "--policy.lam_shift_start_step=2",
)
