# hwm-zoo train-expert stand — SB3 PPO recipe (keys: hwm_agents.experts.train.ExpertRecipe)
env_id: HWM-Stand-v0
steps: 2000000   # shipped at 2M (eval 892 at 2.0M; 3M budget was cut: plateaued since 1M)
envs: 8
action_scale: 0.3      # policy output [-1, 1] -> 0.3 of each joint's range around the keyframe
alive_bonus: 1.0       # shaping, training only
posture_penalty: 0.05  # shaping: - w * |q - q_keyframe|^2
min_pelvis: 0.6        # training-only early termination (m)
n_steps: 512
batch_size: 1024
epochs: 10
learning_rate: 0.0003
log_std_init: -1.0
hidden: [256, 256]
chunk_steps: 200000
