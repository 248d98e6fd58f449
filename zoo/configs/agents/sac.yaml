# SB3 SAC on the HWM tasks (keys: hwm_agents.sb3.SB3SACConfig; unset keys keep SB3's defaults).
# `sb3_config_for("sac", task)` merges `default` with the task's section.
#
# `default` follows HumanoidBench's SAC (jaxrl_m/examples/mujoco, run_mujoco_sac.py and
# sac.py): minibatches of 64, 10k uniform random steps before the first update, lr 3e-4,
# 256x256 ReLU networks, gamma 0.99, tau 0.005, a learned temperature starting at 1.0 (SB3's
# "auto") with target entropy -0.5 * action_dim (-9.5 for the robot's 19 actuators; SB3's "auto"
# would be -19). HumanoidBench runs every task alike, and so do we: a task's section holds
# only what differs for that task.
# rl_zoo/sac.yml must say the same (tests/test_sb3.py checks it).
default:
  batch_size: 64
  learning_starts: 10000
  target_entropy: -9.5
stand: {}
walk: {}
run: {}
reach: {}
door: {}
