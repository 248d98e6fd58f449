# What a 2-core CPU machine can do in about a day: 12 jobs, two at a time. The 8 model-based
# ones take 4.4-8.4 h each on one thread where finished (TD-MPC2 1M with CPU planning 2.6-3.5
# env steps/s per job, evaluations included (result.json segments); DreamerV3-lite small
# 1.5-2.9 beside another job: its stand run took 8.1 h), SAC and PPO under an hour each: ~26 h
# in all (estimated: the finished jobs' result.json wall_s, the unfinished at
# metaworld_trust_region's pace; not timed end to end).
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
