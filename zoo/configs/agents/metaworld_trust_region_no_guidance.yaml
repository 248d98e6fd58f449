# The paper's "no expert guidance" ablation (§4.3) of metaworld_trust_region: λ = 0, no pull of
# the policy prior toward a_ref. MPPI's guidance (a_ref among its candidates, the trust region)
# and the expert-guided seed phase stay, as in metaworld_no_guidance, the same switch on the
# paper's agent.
extends: metaworld_trust_region
default:
  guidance_coef: 0.0
