# The paper's "no state-aware gate" ablation (§4.3) of metaworld_trust_region: w̃ = w, so a_ref is
# the plan alone (Σ wᵢπᵢ) and MPPI plans within 0.1 of it. metaworld_no_gate is the same switch
# on the paper's agent.
extends: metaworld_trust_region
default:
  alpha: 1.0
