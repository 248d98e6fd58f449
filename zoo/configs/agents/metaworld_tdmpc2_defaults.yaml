# The MetaWorld agent with TD-MPC2's own values where the paper's differ: lr 3e-4 (the paper:
# 1e-3) and the discount from the episode length (0.995 on the HWM tasks; the paper: 0.99), so
# the paper's choices can be told apart from the skill-transfer layer's effect.
extends: metaworld
default:
  lr: 3.0e-4
  discount: null
