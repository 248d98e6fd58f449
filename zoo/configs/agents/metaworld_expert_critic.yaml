# metaworld_anchored with a critic of the experts instead of the policy prior (not the paper's).
# - critic_target: reference — the TD target bootstraps from the a_ref stored with each next
#   state, and MPPI values its horizon's end at the current a_ref, held: Q is the value of
#   following the experts, and MPPI plans improvements on them. TD-MPC2's own target follows
#   π, whose actions the buffer never holds here (π alone falls in 23-50 steps, 0.5-0.8 from
#   a_ref), and the anchored run's MPPI drifted off a_ref as that critic learned: 842.1 at 25k,
#   17.1 (0 of 3) at 40k. Forked from its 25k checkpoint with only this key changed
#   (tools/fork_run.py; zoo/results/reference/door/forks/anchored_reference_critic_25k): 842.9 /
#   591.7 / 842.5 at 30k / 35k / 40k (3 / 2 / 3 of 3), acting 0.08 from a_ref at 35k where the
#   anchored run acted 0.25. Neither held: the fork fell to 288.0 / 294.6 at 45k / 50k, and this
#   entry from step 0 evaluates 3.9 at 5k and 313.9 at 10k (seed 0; 15 of 17 training episodes
#   fell): MPPI leaves a_ref for candidates whose terminal Q is extrapolation.
#   metaworld_trust_region adds the trust region that keeps it on the experts.
extends: metaworld_anchored
default:
  critic_target: reference
