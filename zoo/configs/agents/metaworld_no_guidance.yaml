# Ablation of the MetaWorld agent (paper §4.3): no expert guidance of the policy prior (λ = 0).
extends: metaworld
default:
  guidance_coef: 0.0
