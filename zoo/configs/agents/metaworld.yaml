# The MetaWorld agent on the HWM tasks (keys: hwm_agents.hierarchical.MetaWorldConfig: TD-MPC2's
# plus the skill-transfer layer's). Unset keys keep the paper's defaults (§4.1: λ 0.05,
# H 3, γ 0.99, lr 1e-3, batch 256, α 0.7) on TD-MPC2's 5M model with faithful planning; the
# CPU presets override the model and planning as they do for TD-MPC2, so the two compare alike.
# The experts are the shipped library's trained ones that can run on the task's env.
default:
  model_size: 5M
  planning: faithful
  # τ 0.05, not the paper's 0.3: our planner's scores are cosine similarities, whose spread
  # makes softmax(s / 0.3) a blend of whole-body skills, and blended actions fall. The plan
  # alone on the door (tools/plan_alone.py, 10 episodes, docs/metaworld-agent.md, "The plan
  # alone"): 92.9 at τ 0.3, 753.1 at 0.05 (9 of 10 past the 600 bar); on stand and walk τ 0.05
  # recovers each expert exactly.
  planner_temperature: 0.05
stand: {}
walk: {}
run: {}
reach: {}
door: {}
