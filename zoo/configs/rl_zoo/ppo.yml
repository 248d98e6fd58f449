# rl-baselines3-zoo hyperparameters for SB3 PPO on the HWM envs:
#   python -m rl_zoo3.train --algo ppo --env HWM-Walk-v0 --gym-packages hwm_envs \
#       --conf-file zoo/configs/rl_zoo/ppo.yml -f logs/
# The same settings as zoo/configs/agents/ppo.yaml (hwm_agents.sb3.SB3PPO), written out in full
# so SB3 default changes do not move them: HumanoidBench's PPO protocol (4 envs, lr 3e-5,
# minibatch 512, 20M steps, SB3 defaults otherwise). tests/test_sb3.py keeps the two in step.
HWM-Stand-v0: &hwm-ppo
  n_timesteps: !!float 2e7
  policy: 'MlpPolicy'
  n_envs: 4
  normalize: false
  learning_rate: !!float 3e-5
  n_steps: 2048
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  normalize_advantage: true
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  use_sde: false
  sde_sample_freq: -1
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh, log_std_init=0.0, ortho_init=True)"

HWM-Walk-v0:
  <<: *hwm-ppo

HWM-Run-v0:
  <<: *hwm-ppo

HWM-Reach-v0:
  <<: *hwm-ppo

HWM-Door-v0:
  <<: *hwm-ppo
