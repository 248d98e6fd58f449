#!/usr/bin/env bash
# Start (or resume) every long reference run in the background, in two lanes so that two
# processes share the two cores: lane 1 trains the experts and then runs the door preset, lane 2
# the cpu preset (the leaderboard's reference results, zoo/results/reference/<preset>/).
# Every job checkpoints atomically and resumes where a stopped session left it; a finished
# job is skipped. Logs: runs/lanes/*.log.
# Usage: tools/reference_runs.sh [experts] [agents]   (no argument: both lanes)
set -u
cd "$(dirname "$0")/.."
export MUJOCO_GL=egl OMP_NUM_THREADS=1
ZOO=${HWM_ZOO:-.venv/bin/hwm-zoo}  # HWM_ZOO=echo shows the commands without running them
LANES=${HWM_LANES:-runs/lanes}
mkdir -p "$LANES"

expert() {  # train (or resume) one expert to its recipe's budget
  if [ -f "runs/experts/$1/train_state.json" ]; then "$ZOO" train-expert "$1" --resume
  else "$ZOO" train-expert "$1"; fi
}

board() {  # preset: the leaderboard's jobs of `preset`, one at a time, into zoo/results/reference/
  "$ZOO" leaderboard --preset "$1" --out "zoo/results/reference/$1" --workers 1 --no-progress "${@:2}"
}

# lane 1: the experts, then the MetaWorld comparison on the door (seed 0 first)
lane_experts() { expert reach; expert run; board door --seeds 0; board door; }
# lane 2: the cpu preset (TD-MPC2, DreamerV3-lite, SAC, PPO, MetaWorld on stand and walk)
lane_agents() { board cpu; }

lanes=${*:-experts agents}
for lane in $lanes; do
  case $lane in experts|agents) ;; *) echo "unknown lane '$lane' (experts, agents)" >&2; exit 2 ;; esac
done
for lane in $lanes; do
  case $lane in
    experts) nohup bash -c "$(declare -f expert board lane_experts); ZOO=$ZOO; lane_experts" \
               >> "$LANES/experts.log" 2>&1 & ;;
    agents) nohup bash -c "$(declare -f board lane_agents); ZOO=$ZOO; lane_agents" \
              >> "$LANES/agents.log" 2>&1 & ;;
  esac
done
echo "started $lanes: tail -f $LANES/experts.log $LANES/agents.log"
