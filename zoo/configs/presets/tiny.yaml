# A smoke test of the whole pipeline (tests/test_leaderboard.py runs it): two agents with tiny
# networks, one task, a few hundred steps; well under a minute on 2 CPU cores. Its numbers mean
# nothing.
description: >-
  Tiny networks and a few hundred steps: a test of the pipeline, not of the agents.
agents: [ppo, tdmpc2]
tasks: [stand]
seeds: [0]
steps: 300
eval_every: 150
eval_episodes: 1
checkpoint_every: 100
threads_per_job: 1
overrides:
  ppo: {n_envs: 2, n_steps: 64, batch_size: 64, n_epochs: 1}
  # mpc false: acting with the policy prior keeps the 1000-step evaluation episodes cheap (the
  # planner has its own tests)
  tdmpc2: {model_size: 1M, enc_dim: 32, mlp_dim: 64, latent_dim: 32, mpc: false,
           batch_size: 32, seed_steps: 100, pretrain_updates: 5}
