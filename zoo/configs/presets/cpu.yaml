# What a 2-core CPU machine can do overnight: about 9-10 hours with two jobs at a time
# (estimated from the measured speeds in the README: TD-MPC2 1M with CPU planning ~4 and
# DreamerV3-lite small ~3 env steps/s on one thread; not timed end to end). Add seeds with
# --seeds 0 1 2 on a larger machine (more cores run more jobs at once: --workers).
description: >-
  50k steps for the model-based agents (HumanoidBench trains 2M): early learning, not
  convergence. One seed: no ± over seeds.
agents: [tdmpc2, dreamerv3, sac, ppo, metaworld]
ours: metaworld
tasks: [stand, walk]
seeds: [0]
steps: {default: 50000, sac: 200000, ppo: 1000000}
eval_every: {default: 5000, sac: 20000, ppo: 50000}
eval_episodes: 3
checkpoint_every: {default: 2500, sac: 20000, ppo: 50000}
threads_per_job: 1
reference_experts: true
# the experts composed by the MetaWorld plan, without learning (a few evaluation episodes)
reference_plan: true
overrides:
  tdmpc2: {model_size: 1M, planning: cpu}
  metaworld: {model_size: 1M, planning: cpu}
  dreamerv3: {preset: small}
