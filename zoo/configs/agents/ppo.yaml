# SB3 PPO on the HWM tasks (keys: hwm_agents.sb3.SB3PPOConfig; unset keys keep SB3's defaults).
# `sb3_config_for("ppo", task)` merges `default` with the task's section.
#
# `default` is HumanoidBench's PPO protocol (ppo/run_sb3_ppo.py, SB3 2.3.2): 4 envs, lr 3e-5,
# minibatches of 512, otherwise SB3's defaults (MlpPolicy 64x64 tanh, n_steps 2048, no
# observation or reward normalization). HumanoidBench runs every task alike, and so do we:
# a task's section holds only what differs for that task.
# rl_zoo/ppo.yml must say the same (tests/test_sb3.py checks it).
default:
  n_envs: 4
  learning_rate: 3.0e-5
  batch_size: 512
stand: {}
walk: {}
run: {}
reach: {}
door: {}
