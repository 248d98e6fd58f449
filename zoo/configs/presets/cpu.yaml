# What a 2-core CPU machine can do in about a day: 12 jobs, the 8 model-based ones ~4 h each
# on one thread (TD-MPC2 1M with CPU planning ~3.5-4, DreamerV3-lite small ~2.5-3 env steps/s,
# measured from the reference runs' logs), two at a time: ~17 h (estimated, not timed end to end).
# Add seeds with --seeds 0 1 2 on a larger machine (more cores run more jobs at once: --workers).
description: >-
  50k steps for the model-based agents (HumanoidBench trains 2M): early learning, not
  convergence. One seed: no ± over seeds.
# metaworld_anchored: the variant of ours that holds the door (zoo/configs/agents/metaworld_anchored.yaml)
agents: [tdmpc2, dreamerv3, sac, ppo, metaworld, metaworld_anchored]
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
  metaworld_anchored: {model_size: 1M, planning: cpu}
  dreamerv3: {preset: small}
