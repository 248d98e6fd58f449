# Ablation of the MetaWorld agent (paper §4.3): no state-aware gate: w̃ = w.
extends: metaworld
default:
  alpha: 1.0
