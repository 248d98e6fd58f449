# rl-baselines3-zoo hyperparameters for SB3 SAC on the HWM envs:
#   python -m rl_zoo3.train --algo sac --env HWM-Walk-v0 --gym-packages hwm_envs \
#       --conf-file zoo/configs/rl_zoo/sac.yml -f logs/
# The same settings as zoo/configs/agents/sac.yaml (hwm_agents.sb3.SB3SAC), written out in full
# so SB3 default changes do not move them: HumanoidBench's SAC (minibatch 64, 10k random steps,
# target entropy -0.5 * 19 actuators, 10M steps, SB3 defaults otherwise). tests/test_sb3.py
# keeps the two in step.
HWM-Stand-v0: &hwm-sac
  n_timesteps: !!float 1e7
  policy: 'MlpPolicy'
  n_envs: 1
  normalize: false
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  learning_starts: 10000
  batch_size: 64
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  target_update_interval: 1
  target_entropy: -9.5
  use_sde: false
  sde_sample_freq: -1
  use_sde_at_warmup: false
  policy_kwargs: "dict(net_arch=[256, 256], activation_fn=nn.ReLU, log_std_init=-3.0, n_critics=2)"

HWM-Walk-v0:
  <<: *hwm-sac

HWM-Run-v0:
  <<: *hwm-sac

HWM-Reach-v0:
  <<: *hwm-sac

HWM-Door-v0:
  <<: *hwm-sac
