# The README's main job (`make leaderboard`): about 15 minutes on 2 CPU cores, two jobs at a
# time with one torch thread each. One task (stand, where a pretrained expert shows what the
# task looks like solved), one seed, and budgets that fit: on one core TD-MPC2 (1M, CPU
# planning) trains ~3-4 env steps/s and DreamerV3-lite small ~3 after their random seed phases,
# SAC ~100 after its 10k random steps, PPO ~1000.
description: >-
  Every run here is far below convergence (HumanoidBench trains 2M steps per run, the experts
  2M PPO steps): this shows where each agent stands after a few CPU minutes, next to the
  pretrained stand expert for scale. For real comparisons run the cpu or paper preset.
agents: [metaworld, tdmpc2, dreamerv3, sac, ppo]
ours: metaworld
tasks: [stand]
seeds: [0]
steps: {default: 2000, sac: 20000, ppo: 50000}
eval_every: {default: 500, sac: 5000, ppo: 10000}
eval_episodes: 2
threads_per_job: 1
# an eval.mp4 of one evaluation episode per job (needs headless rendering: MUJOCO_GL=egl)
video: true
reference_experts: true
# the experts composed by the MetaWorld plan, without learning (a few evaluation episodes)
reference_plan: true
overrides:
  # CPU settings: the 1M model with CPU planning, and a seed phase of one episode's worth of
  # steps with 200 pretraining updates (the default, 5 episodes and 5000 updates, alone would
  # take the whole budget).
  tdmpc2: {model_size: 1M, planning: cpu, seed_steps: 1000, pretrain_updates: 200}
  # the same TD-MPC2 under the skill-transfer layer (the paper's lr, γ, α, λ otherwise; τ 0.05
  # from zoo/configs/agents/metaworld.yaml)
  metaworld: {model_size: 1M, planning: cpu, seed_steps: 1000, pretrain_updates: 200}
  dreamerv3: {preset: small}
