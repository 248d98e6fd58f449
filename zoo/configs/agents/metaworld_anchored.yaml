# A variant of the MetaWorld agent, not a paper ablation: a_ref anchors both the gate and MPPI.
# - gate_prior: plan — p(i|s) ∝ w_i·exp(φ(s)ᵀψ_i), so an untrained gate gives p ≈ w and a_ref
#   starts as the plan alone. The paper's p starts uniform: (1 − α) = 30% of w̃ spread over all
#   six experts. On HWM-Door a_ref alone with that untrained gate scores 277.8 ± 321.6 (10
#   episodes, the leaderboard's evaluation seeds; zoo/results/reference/door/
#   untrained_gate_probe_seed0.txt), against 753.1 for the plan alone.
# - mpc_ref_coef: 0.3, mpc_ref_scale: value — MPPI's objective also pays
#   0.3 · mean_n |value_n| · mean_t ‖a_t − a_ref‖² (the paper's "a_ref is incorporated into the
#   optimization objective", read as the planner's; in units of the candidates' mean |value| as
#   TD3+BC divides its Q term by mean |Q|). Without it MPPI's untrained value estimate picks
#   candidates far from a_ref: the paper's agent falls within 15 steps at step 0, and at 50k
#   steps (four-expert library) its critic still ranked the exact a_ref candidate at a median
#   77th of 128 (tools/mppi_reference_probe.py). Its run with the gate held (below) paid a fixed
#   1 · ‖·‖²: it fell from 844.2 at step 0 to 286.2 (5k) and 158.6 (10k) as the values grew (the
#   candidates' mean |value| was 40 at 10k), and on that 10k checkpoint the value-scaled
#   coefficient 0.03 / 0.1 / 0.3 gives 316.6 / 525.6 / 833.8 (3 episodes; zoo/results/
#   reference/door/superseded/metaworld_anchored_abs1/mppi_probe_10k.txt): 0.3 is the smallest
#   of those that held the plan's return.
# Before learning, on the door (`python tools/first_evaluation.py --preset door --entries
# metaworld metaworld_anchored` and `--entries metaworld --set mpc_ref_coef=1`; 3 episodes,
# the step-0 evaluation of the leaderboard's jobs): metaworld 1.2, mpc_ref_coef alone 268.6,
# both 844.2 (at mpc_ref_coef 1, absolute).
# - gate_entropy_coef: 0.03 — with the plan prior the gate's regularizer is c·KL(p ‖ w), a cost
#   for moving weight off the plan. At the default c = 1e-3 nothing held the gate: its first run
#   moved p onto the run expert (w = 1e-6) during the 5000 pretraining updates and fell from
#   844.2 (step 0) to 14.0 (5k; zoo/results/reference/door/superseded/metaworld_anchored_c0.001).
#   Trained against that run's 5k critic (fixed) for 2000 steps, fresh gates end at KL(p ‖ w)
#   1.600 / 0.082 / 0.009 / 0.001 for c = 0.001 / 0.01 / 0.03 / 0.1 (tools/gate_prior_probe.py,
#   output gate_prior_probe.txt in that folder): 0.03 lets the gate reweight the plan's own
#   experts and costs about 14c per unit of weight moved onto an expert the plan rules out.
extends: metaworld
default:
  gate_prior: plan
  mpc_ref_coef: 0.3
  mpc_ref_scale: value
  gate_entropy_coef: 0.03
