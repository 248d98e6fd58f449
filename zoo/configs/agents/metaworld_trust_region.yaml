# metaworld_expert_critic with a trust region for MPPI (not the paper's).
# - mpc_ref_radius: 0.1 — every action MPPI scores or takes lies within 0.1 of a_ref (the
#   candidates beyond move radially onto the ball's surface; `TDMPC2._feasible`), in training
#   and at evaluation. Without it MPPI leaves a_ref for actions whose value is the critic's
#   extrapolation: the fresh metaworld_expert_critic run fell at once at 5k (3.9, 40-step
#   episodes; its best candidates' terminal Q 30.4 where a_ref's was 7.3) and in 15 of its 17
#   training episodes from 5k to 10k. Forked from that run's 5k checkpoint with only this key
#   set (tools/fork_run.py; zoo/results/reference/door/forks/expert_critic_radius01_5k):
#   844.4 ± 14.1 (3 of 3) at 10k, no training episode fell; with 0.3 instead: 307.6 (1 of 3).
#   One seed and one fork: this entry runs it from step 0. Details: docs/metaworld-agent.md,
#   "The experts' critic does not hold".
extends: metaworld_expert_critic
default:
  mpc_ref_radius: 0.1
