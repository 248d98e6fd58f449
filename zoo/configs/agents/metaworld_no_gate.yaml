# Ablation of the MetaWorld agent (paper §4.3): no state-aware gate: w̃ = w.
# Everything else as zoo/configs/agents/metaworld.yaml.
agent: metaworld
default:
  model_size: 5M
  planning: faithful
  planner_temperature: 0.05  # not the paper's 0.3: see metaworld.yaml
  alpha: 1.0
stand: {}
walk: {}
run: {}
reach: {}
door: {}
