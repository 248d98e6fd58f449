#!/usr/bin/env bash
# Start (or resume) every long reference run in the background, in two lanes so that two
# processes share the two cores: lane 1 runs the door preset, lane 2
# the cpu preset (the leaderboard's reference results, zoo/results/reference/<preset>/).
# Every job checkpoints atomically and resumes where a stopped session left it; a finished
# job is skipped. Logs: runs/lanes/*.log.
# Usage: tools/reference_runs.sh [door] [cpu]   (no argument: both lanes)
set -u
cd "$(dirname "$0")/.."
export MUJOCO_GL=egl OMP_NUM_THREADS=1
ZOO=${HWM_ZOO:-.venv/bin/hwm-zoo}  # HWM_ZOO=echo shows the commands without running them
LANES=${HWM_LANES:-runs/lanes}
mkdir -p "$LANES"

board() {  # preset: the leaderboard's jobs of `preset`, one at a time, into zoo/results/reference/
  "$ZOO" leaderboard --preset "$1" --out "zoo/results/reference/$1" --workers 1 --no-progress "${@:2}"
}

# lane 1: the MetaWorld comparison on the door, with the published experts (`hwm-zoo
# train-expert NAME [--resume]` retrains one: hours; runs/ is not committed). The rows the
# table lacks most come first: flat TD-MPC2's three seeds (the comparison's other side; all
# finished, so that line only checks them), the three ablations of the variant that holds the door, the paper's agent and DreamerV3-lite
# (seed 0 each); then every other seed-0 job, then the rest.
lane_door() {
  board door --agents tdmpc2
  board door --seeds 0 --agents metaworld_trust_region_no_gate metaworld_trust_region_uniform \
    metaworld_trust_region_no_guidance
  board door --seeds 0 --agents metaworld dreamerv3
  board door --seeds 0
  board door
}
# lane 2: the cpu preset (TD-MPC2, DreamerV3-lite, SAC, PPO, MetaWorld on stand and walk), the
# MetaWorld agents first: the other agents' rows are finished
lane_cpu() { board cpu --agents metaworld_trust_region metaworld; board cpu; }

lanes=${*:-door cpu}
for lane in $lanes; do
  case $lane in door|cpu) ;; *) echo "unknown lane '$lane' (door, cpu)" >&2; exit 2 ;; esac
done
for lane in $lanes; do
  case $lane in
    door) nohup bash -c "$(declare -f board lane_door); ZOO=$ZOO; lane_door" \
            >> "$LANES/door.log" 2>&1 & ;;
    cpu) nohup bash -c "$(declare -f board lane_cpu); ZOO=$ZOO; lane_cpu" \
           >> "$LANES/cpu.log" 2>&1 & ;;
  esac
done
echo "started $lanes: tail -f $LANES/door.log $LANES/cpu.log"
echo "what each job has left: $ZOO leaderboard --preset door --out zoo/results/reference/door --status (or cpu)"
