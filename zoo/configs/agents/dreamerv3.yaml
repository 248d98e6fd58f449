# DreamerV3-lite on the HWM tasks (keys: hwm_agents.dreamer.DreamerConfig; unset keys keep the
# V1 defaults). The leaderboard merges `default` with the task's section, then the preset's
# `overrides` for this entry (the CPU presets: preset small).
#
# `default` is the size of HumanoidBench's DreamerV3 (`medium`: deter 1024, units 640, 3 layers,
# train_ratio 64), on every task alike. A task's section holds only what differs for that task.
default:
  preset: medium
stand: {}
walk: {}
run: {}
reach: {}
door: {}
