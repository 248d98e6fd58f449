#!/usr/bin/env bash
# Start (or resume) every long reference run in the background, in two lanes so that two
# processes share the two cores: lane 1 trains the experts, lane 2 the agents' 50k-step runs.
# Every job checkpoints atomically and resumes where a stopped session left it; a finished
# job is skipped. Logs: runs/lanes/*.log.   Usage: tools/reference_runs.sh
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

agent() {  # agent env preset-overrides...: a 50k-step job, seed 0
  local agent=$1 env=$2; shift 2
  "$ZOO" train "$agent" "$env" --steps 50000 --out "zoo/results/$agent/$env/seed0" \
    --eval-every 5000 --eval-episodes 3 --checkpoint-every 2500 --set threads=1 "$@"
}

lane_experts() { expert reach; expert run; }
lane_agents() {
  agent tdmpc2 HWM-Stand-v0 --set model_size=1M --set planning=cpu
  agent tdmpc2 HWM-Walk-v0 --set model_size=1M --set planning=cpu
  agent dreamerv3 HWM-Stand-v0 --set preset=small
  agent dreamerv3 HWM-Walk-v0 --set preset=small
}

nohup bash -c "$(declare -f expert lane_experts); ZOO=$ZOO; lane_experts" \
  >> "$LANES/experts.log" 2>&1 &
nohup bash -c "$(declare -f agent lane_agents); ZOO=$ZOO; lane_agents" \
  >> "$LANES/agents.log" 2>&1 &
echo "started: tail -f $LANES/experts.log $LANES/agents.log"
