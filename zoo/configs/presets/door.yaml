# The MetaWorld agent's claim on a CPU (issue 8, paper Table 1 and §4.3): the agent and its three
# ablations against flat TD-MPC2 on the door, 3 seeds, 50k env steps each, every model-based
# entry with the same 1M model and CPU planning; then DreamerV3-lite (small, 50k) and the
# model-free baselines at the cpu preset's budgets (SAC 200k, PPO 1M env steps: they are cheap
# per step and need many more), and three variants of ours, each adding one thing to the one
# before: metaworld_anchored (the gate starts at the plan's weights and MPPI pays for straying
# from a_ref), metaworld_expert_critic (a critic of the experts) and metaworld_trust_region
# (MPPI within 0.1 of a_ref); see their YAMLs. The paper's three ablations run twice: on the
# paper's agent (metaworld_uniform, _no_gate, _no_guidance) and on metaworld_trust_region, the
# variant that holds the door (metaworld_trust_region_uniform, _no_gate, _no_guidance), since
# ablations of an agent that does not open the door cannot show what each part adds; those run
# first. 42 jobs; measured on one core (the finished jobs' result.json wall_s), a MetaWorld-family
# job takes 5.6-6.4 h (its evaluations run 1000-step MPPI episodes), TD-MPC2 4.3-5.8 h,
# DreamerV3-lite ~8.3 h (its cpu runs): about 220 core-hours (estimated from the means), days on
# 2 cores, hours on a cluster (`--backend ray`). The bar to aim at: MetaWorld clears the door's
# 600 where TD-MPC2 does not.
description: >-
  50k env steps per model-based run (HumanoidBench trains 2M): the question is whether the
  experts' guidance opens the door early, where flat TD-MPC2 cannot yet.
# the headline pair first: a sweep stopped early has compared them
agents: [metaworld, tdmpc2, metaworld_anchored, metaworld_expert_critic, metaworld_trust_region,
         metaworld_trust_region_uniform, metaworld_trust_region_no_gate,
         metaworld_trust_region_no_guidance, metaworld_uniform, metaworld_no_gate,
         metaworld_no_guidance, dreamerv3, sac, ppo]
ours: metaworld
tasks: [door]
seeds: [0, 1, 2]
steps: {default: 50000, sac: 200000, ppo: 1000000}
eval_every: {default: 5000, sac: 20000, ppo: 50000}
eval_episodes: 3
# The table's result: the last evaluation, over 10 episodes. The experts fall in about 1 of 10
# door episodes (the plan alone: 9 of 10; a_ref alone on metaworld_trust_region's 10k
# checkpoint: 9 of 10), and over 3 episodes one fall moves the mean by ~280, below the bar.
final_eval_episodes: 10
checkpoint_every: {default: 2500, sac: 20000, ppo: 50000}
threads_per_job: 1
reference_experts: true
# the experts composed by the MetaWorld plan, without learning (a few evaluation episodes)
reference_plan: true
overrides:
  tdmpc2: {model_size: 1M, planning: cpu}
  metaworld: {model_size: 1M, planning: cpu}
  metaworld_anchored: {model_size: 1M, planning: cpu}
  metaworld_expert_critic: {model_size: 1M, planning: cpu}
  metaworld_trust_region: {model_size: 1M, planning: cpu}
  metaworld_trust_region_uniform: {model_size: 1M, planning: cpu}
  metaworld_trust_region_no_gate: {model_size: 1M, planning: cpu}
  metaworld_trust_region_no_guidance: {model_size: 1M, planning: cpu}
  metaworld_uniform: {model_size: 1M, planning: cpu}
  metaworld_no_gate: {model_size: 1M, planning: cpu}
  metaworld_no_guidance: {model_size: 1M, planning: cpu}
  dreamerv3: {preset: small}
