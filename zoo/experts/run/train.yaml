# hwm-zoo train-expert run — SB3 PPO recipe (keys: hwm_agents.experts.train.ExpertRecipe)
env_id: HWM-Run-v0
steps: 4000000
envs: 8
action_scale: 0.6
alive_bonus: 0.5
posture_penalty: 0.005
min_pelvis: 0.6
n_steps: 512
batch_size: 1024
epochs: 10
learning_rate: 0.0003
log_std_init: -1.0
hidden: [256, 256]
chunk_steps: 200000
init_from: walk              # curriculum: start from the walk expert's policy (value net fresh)
eval_episodes: 5
