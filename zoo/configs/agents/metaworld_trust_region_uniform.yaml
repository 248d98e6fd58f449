# The paper's "no semantic planning" ablation (§4.3) of metaworld_trust_region, the variant of ours
# that holds the door: uniform expert weights, one plan step. With gate_prior: plan the gate then
# starts uniform too, so a_ref starts as the mean of all six experts' actions, and the trust
# region keeps MPPI within 0.1 of it. metaworld_uniform is the same switch on the paper's agent.
extends: metaworld_trust_region
default:
  planner: uniform
