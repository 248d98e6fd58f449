# The MetaWorld agent on the HWM tasks (keys: hwm_agents.hierarchical.MetaWorldConfig: TD-MPC2's
# plus the skill-transfer layer's). Unset keys keep the paper's defaults (§4.1: τ 0.3, λ 0.05,
# H 3, γ 0.99, lr 1e-3, batch 256, α 0.7) on TD-MPC2's 5M model with faithful planning; the
# CPU presets override the model and planning as they do for TD-MPC2, so the two compare alike.
# The experts are the shipped library's trained ones that can run on the task's env.
default:
  model_size: 5M
  planning: faithful
stand: {}
walk: {}
run: {}
reach: {}
door: {}
