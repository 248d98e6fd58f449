# The MetaWorld agent's claim on a CPU (issue 8, paper Table 1 and §4.3): the agent and its three
# ablations against flat TD-MPC2 on the door, 3 seeds, 50k env steps each, every model-based
# entry with the same 1M model and CPU planning. 15 jobs of ~3.5 h on one core each (TD-MPC2 1M
# with CPU planning runs ~4 env steps/s on one thread): days on 2 cores, hours on a cluster
# (`--backend ray`). The bar to aim at: MetaWorld clears the door's 600 where TD-MPC2 does not.
description: >-
  50k env steps per run (HumanoidBench trains 2M): the question is whether the experts' guidance
  opens the door early, where flat TD-MPC2 cannot yet.
# the headline pair first: a sweep stopped early has compared them
agents: [metaworld, tdmpc2, metaworld_uniform, metaworld_no_gate, metaworld_no_guidance]
ours: metaworld
tasks: [door]
seeds: [0, 1, 2]
steps: 50000
eval_every: 5000
eval_episodes: 3
checkpoint_every: 2500
threads_per_job: 1
reference_experts: true
overrides:
  tdmpc2: {model_size: 1M, planning: cpu}
  metaworld: {model_size: 1M, planning: cpu}
  metaworld_uniform: {model_size: 1M, planning: cpu}
  metaworld_no_gate: {model_size: 1M, planning: cpu}
  metaworld_no_guidance: {model_size: 1M, planning: cpu}
