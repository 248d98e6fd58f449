# Ablation of the MetaWorld agent (paper §4.3): no semantic planning: uniform expert weights, one plan step.
extends: metaworld
default:
  planner: uniform
