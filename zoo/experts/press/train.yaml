# hwm-zoo train-expert press — SB3 PPO recipe (keys: hwm_agents.experts.train.ExpertRecipe)
# The skill no other expert has (tools/door_probe.py: reach fed the handle turns the lever at
# most 0.32 of the 0.75 rad the latch needs): press the door's lever down past the latch with
# the left hand and hold it, standing. Trained on HWM-Door with the door's own reward terms
# reweighted toward the lever (env_kwargs: no door-opening or passage terms), starting from the
# reach expert with the handle fed as its goal (init_parts), so the first policy already
# reaches for the grip.
# Try 1 (proximity to the grip itself, learning rate 1e-4),
# stopped after 802,816 steps, held the hand at the grip but turned the lever at most 0.15 rad.
# This recipe (try 2) draws the hand 8 cm above the grip (proximity_height), whence pushing down
# turns the lever: at 2.0M steps it presses past the latch in 10 of 10 episodes (HWM-Door
# return 363; zoo/results/experts/press_attempt/; docs/experts.md, "Two door skills, press and
# through").
env_id: HWM-Door-v0
env_kwargs:
  stand_weight: 0.5      # standing · upright · small_control
  handle_weight: 2.0     # tol(q_h, (0.75, 2), margin 0.75, linear): 0.1 at rest, 1 past the latch
  proximity_weight: 1.0  # tol(hand-grip distance, (0, 0.25), margin 1, linear)
  proximity_height: 0.08 # ... measured to a point 8 cm above the grip (it moves with the lever)
  door_open_weight: 0.0
  passage_weight: 0.0
init_from: reach
init_parts: {handle_rel: goal_rel}
# Then, resumed from try 2 at 2,002,944 steps (`--resume`, its PPO state): 1M more steps with
# half the episodes starting where walk hands over in the door plan (start_after: walk acts
# until near_handle). Try 2 fell in 3 of 5 plan episodes when it took over mid-stride.
start_after: [{expert: walk, until: near_handle, max_steps: 100}]
start_fraction: 0.5
steps: 3000000
envs: 8
action_scale: 0.5        # reach's
alive_bonus: 0.5
posture_penalty: 0.01
min_pelvis: 0.6
n_steps: 512
batch_size: 1024
epochs: 10
learning_rate: 0.0003
hidden: [256, 256]
chunk_steps: 200000
eval_episodes: 5
