# HumanoidBench-scale budgets (2M env steps per run, 3 seeds) on the paper's Table 1 tasks, with
# each agent at its published size (zoo/configs/agents: TD-MPC2 5M with faithful planning,
# DreamerV3 medium). For GPUs or a cluster: `--backend ray --address HEAD:6379` reserves
# gpus_per_job for each Ray task (the local backend uses device="auto" and ignores it).
description: >-
  2M env steps per run and 3 seeds, as HumanoidBench reports its baselines.
agents: [metaworld, metaworld_uniform, metaworld_no_gate, metaworld_no_guidance,
         metaworld_tdmpc2_defaults, tdmpc2, dreamerv3, sac, ppo]
ours: metaworld
tasks: [stand, walk, run, door]
seeds: [0, 1, 2]
steps: 2000000
eval_every: 50000
eval_episodes: 10
checkpoint_every: 50000
threads_per_job: 2
gpus_per_job: {default: 1, ppo: 0}  # SB3's PPO with an MLP policy runs best on the CPU
reference_experts: true
# the experts composed by the MetaWorld plan, without learning (a few evaluation episodes)
reference_plan: true
