#!/bin/bash
# The CLAW image row of docs/log/2026-12-25-table3-headroom.md, section 6 (issue 37): CLAW trained on
# action-free arm + hand play with claw-demo's cpu-preset stages (record_play_*, merge_play, train_claw;
# the flags are claw-demo's, printed by `claw-demo --oracle=false --dry_run=true`), its latents of the
# 200 push_duck task videos that `probe_act_scratch.py --pretrain_videos 200` recorded, claw_act
# pretrained on them for 4000 steps, fine-tuned on the 20 demos and evaluated on seeds 2000..2099.
# Run probe_act_scratch.py's oracle row first (it records the videos and the demos under $CACHE).
#   OMP_NUM_THREADS=1 bash experiments/table3_claw_image_row.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=egl HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} PYTHONUNBUFFERED=1
B=$PWD/.venv/bin; CACHE=${CACHE:-/tmp/probe_act}; D=${OUT:-/tmp/probe_table3_claw}
V=$CACHE/push_duck_wide_videos200_from300000; DEMOS=$CACHE/demos_push_duck; mkdir -p $D
t() { local s=$(date +%s); "$@"; echo "[$(date +%T)] $(( $(date +%s) - s )) s: ${*:1:2}" >> $D/times.txt; }
ACT="--policy.dim_model=128 --policy.dim_feedforward=512 --policy.n_heads=4 --policy.n_encoder_layers=1 --policy.n_decoder_layers=1 --policy.n_vae_encoder_layers=1 --policy.chunk_size=10 --policy.n_action_steps=10 --policy.backbone_layer=layer2 --policy.channels_last=true --policy.backbone_image_size=32 --policy.pretrained_backbone_weights=null"
COMMON="--num_workers=0 --seed=1000 --policy.device=cpu --policy.push_to_hub=false --wandb.enable=false --dataset.video_backend=torchcodec"
[ -e $D/datasets/play_ur5e/meta/info.json ] || t $B/claw-sim-record --mode=play --embodiment=ur5e --episodes=20 --play_steps=100 --seed=100000 --repo_id=local/claw_demo_play_ur5e --root=$D/datasets/play_ur5e
[ -e $D/datasets/play_hand/meta/info.json ] || t $B/claw-sim-record --mode=play --embodiment=hand --episodes=20 --play_steps=100 --seed=200000 --repo_id=local/claw_demo_play_hand --root=$D/datasets/play_hand
[ -e $D/datasets/play/meta/info.json ] || t $B/lerobot-edit-dataset --new_repo_id=local/claw_demo_play --new_root=$D/datasets/play --operation.type=merge --operation.repo_ids=[local/claw_demo_play_ur5e,local/claw_demo_play_hand] --operation.roots=[$D/datasets/play_ur5e,$D/datasets/play_hand]
CK=$D/train/claw/checkpoints/last/pretrained_model
[ -e $CK/model.safetensors ] || t $B/lerobot-train --policy.type=claw --policy.preset=small --policy.image_size=16 --policy.lam_dim=48 --policy.lam_depth=2 --policy.wm_dim=64 --policy.wm_depth=2 --policy.num_action_tokens=2 --policy.optimizer_lr=2e-3 --policy.optimizer_betas=[0.9,0.99] --policy.num_sampling_steps=20 --policy.frame_stride=3 --policy.lam_tokens=fusion --policy.lam_latent_norm=batch_l2 --policy.wm_action_conditioning=adaln --policy.diffusion_target=residual --policy.prediction=v --policy.lam_shift=2 --policy.lam_shift_start_step=500 --policy.adversarial_steps=3000 --dataset.repo_id=local/claw_demo_play --dataset.root=$D/datasets/play --output_dir=$D/train/claw --steps=3000 --batch_size=48 --save_freq=3000 --log_freq=50 --num_workers=1 --seed=1000 --policy.device=cpu --policy.push_to_hub=false --wandb.enable=false > $D/train_claw.log 2>&1
[ -e $D/datasets/videos_latent/meta/info.json ] || t $B/claw-relabel --dataset.repo_id=local/claw_task_videos_push_duck --dataset.root=$V --policy.path=$CK --output_repo_id=local/claw_task_videos_latent --output_root=$D/datasets/videos_latent > $D/relabel.log 2>&1
P=$D/train/claw_act_pretrain_videos_p4000/checkpoints/last/pretrained_model
[ -e $P/model.safetensors ] || t $B/lerobot-train --policy.type=claw_act --policy.stage=pretrain $ACT --dataset.repo_id=local/claw_task_videos_latent --dataset.root=$D/datasets/videos_latent --output_dir=$D/train/claw_act_pretrain_videos_p4000 --steps=4000 --batch_size=16 --save_freq=4000 --log_freq=50 $COMMON > $D/pretrain.log 2>&1
F=$D/train/claw_act_videos_p4000_push_duck/checkpoints/last/pretrained_model
[ -e $F/model.safetensors ] || t $B/lerobot-train --policy.path=$P --policy.stage=finetune --dataset.repo_id=local/claw_demo_push_duck --dataset.root=$DEMOS --output_dir=$D/train/claw_act_videos_p4000_push_duck --steps=1000 --batch_size=16 --save_freq=1000 --log_freq=50 $COMMON > $D/finetune.log 2>&1
[ -e $D/eval/claw_videos_p4000/eval_info.json ] || t $B/lerobot-eval --policy.path=$F --env.type=claw_ur5 --env.task=push_duck --env.layout=wide --eval.n_episodes=100 --eval.batch_size=5 --eval.use_async_envs=false --policy.device=cpu --seed=2000 --output_dir=$D/eval/claw_videos_p4000 > $D/eval.log 2>&1
echo done >> $D/times.txt
