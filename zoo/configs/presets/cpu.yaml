# What a 2-core CPU machine can do in about a day: 12 jobs, two at a time. The 8 model-based
# ones take 4-8 h each on one thread (TD-MPC2 1M with CPU planning ~3.5-4 env steps/s,
# DreamerV3-lite small 1.5-2.9 beside another job: its stand run took 8.1 h), SAC and PPO under
# an hour each: ~20 h in all (estimated from the reference runs' logs, not timed end to end).
# Add seeds with --seeds 0 1 2 on a larger machine (more cores run more jobs at once: --workers).
description: >-
  50k steps for the model-based agents (HumanoidBench trains 2M): early learning, not
  convergence. One seed: no ± over seeds.
# metaworld_trust_region: the variant of ours that holds the door (zoo/configs/agents/
# metaworld_trust_region.yaml; the door preset's table); its stand run ran 2026-12-21 to 22 (891.3),
# its walk run is at 20k (849.8 at 20k)
agents: [tdmpc2, dreamerv3, sac, ppo, metaworld, metaworld_trust_region]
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
  metaworld_trust_region: {model_size: 1M, planning: cpu}
  dreamerv3: {preset: small}
