# Ablation of the MetaWorld agent (paper §4.3): no semantic planning: uniform expert weights, one plan step.
# Everything else as zoo/configs/agents/metaworld.yaml.
agent: metaworld
default:
  model_size: 5M
  planning: faithful
  planner: uniform
stand: {}
walk: {}
run: {}
reach: {}
door: {}
