# A variant of the MetaWorld agent, not a paper ablation: a_ref also enters MPPI's objective,
# which pays mpc_ref_coef · mean_t ‖a_t − a_ref‖² (the paper's "a_ref is incorporated into the
# optimization objective", read as the planner's). Why: on the door, the critic of the default
# agent ranks the exact a_ref candidate low among MPPI's 128 (median 77th at 50k steps, an
# elite in 5% of steps), so it acts far from experts whose composition alone scores ~10x more
# (tools/mppi_reference_probe.py); evaluated at act
# time on the seed-0 checkpoint at 50k (3 episodes each), c = 0 / 0.3 / 1 / 3 / 10 gave
# 4.7 / 26.5 / 82.1 / 54.5 / 57.6 (c = 10 acts with a_ref exactly).
# Everything else as zoo/configs/agents/metaworld.yaml.
agent: metaworld
default:
  model_size: 5M
  planning: faithful
  planner_temperature: 0.05  # not the paper's 0.3: see metaworld.yaml
  mpc_ref_coef: 1.0
stand: {}
walk: {}
run: {}
reach: {}
door: {}
