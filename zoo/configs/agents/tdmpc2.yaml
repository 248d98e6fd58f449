# TD-MPC2 on the HWM tasks (keys: hwm_agents.tdmpc2.TDMPC2Config; unset keys keep its defaults,
# the official code's). The leaderboard merges `default` with the task's section, then the
# preset's `overrides` for this entry (the CPU presets: model_size 1M, planning cpu).
#
# `default` is HumanoidBench's TD-MPC2: the official code and its defaults (5M parameters,
# MPPI with 512 samples x 6 iterations, seed phase and pretraining of 5 episodes), on every task
# alike. A task's section holds only what differs for that task.
default:
  model_size: 5M
  planning: faithful
stand: {}
walk: {}
run: {}
reach: {}
door: {}
