# Ablation of the MetaWorld agent (paper §4.3): no state-aware gate: w̃ = w.
# Everything else as zoo/configs/agents/metaworld.yaml.
agent: metaworld
default:
  model_size: 5M
  planning: faithful
  alpha: 1.0
stand: {}
walk: {}
run: {}
reach: {}
door: {}
