# hwm-zoo train-expert through — SB3 PPO recipe (keys: hwm_agents.experts.train.ExpertRecipe)
# The door's last skill: take over from press once the door is ajar, push it open and get
# through the doorway, standing. Walk and run fall after bursting through from a standing
# start (tools/door_probe.py --unlatched), and walk taking over from press falls at once
# (the plan alone, docs/metaworld-agent.md): no shipped expert has seen press's end states.
# So every episode starts where press hands over in the plan (start_after: the plan's steps
# before it), and the reward is HWM-Door's own (its lever and proximity terms are what press
# earned already).
# Warm-started from walk (its proprio weights; the door's state starts at zero weight).
env_id: HWM-Door-v0
init_from: walk
# Steps 0-1.2M started after press alone (press's try-2 policy, from the reset pose: 815 at 1M,
# the policy the first door plans used). Then resumed (--resume, its PPO state) with the whole
# hand-over of the door plan: walk until near_handle, then press (3M steps, itself trained to
# take over from walk) until door_ajar.
start_after:
  - {expert: walk, until: near_handle, max_steps: 100}
  - {expert: press, until: door_ajar, max_steps: 300}
steps: 2000000
envs: 8
action_scale: 0.5        # walk's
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
