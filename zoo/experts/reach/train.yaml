# hwm-zoo train-expert reach — SB3 PPO recipe (keys: hwm_agents.experts.train.ExpertRecipe)
env_id: HWM-Reach-v0
steps: 2000000      # the 2026-12-14 run peaked at 1.4M and degraded after
envs: 8
action_scale: 0.5
alive_bonus: 1.0
posture_penalty: 0.01
min_pelvis: 0.6
distance_penalty: 1.0       # shaping: - w * |hand - goal|
handle_goal_fraction: 0.5   # half the episodes draw goals in the door handle's region
n_steps: 512
batch_size: 1024
epochs: 10
learning_rate: 0.0003
log_std_init: -1.0
hidden: [256, 256]
chunk_steps: 200000
eval_episodes: 10           # goals vary a lot per episode: 5 gave a std of ~3700
