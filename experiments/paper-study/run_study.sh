#!/usr/bin/env bash
# The paper's study in simulation, end to end, for each backend named (default: both):
#   bash experiments/paper-study/run_study.sh [sapien] [pybullet] [TRIALS]   (TRIALS: a Hydra
#   sweep value, default 'range(5)')
# Before it, once per backend: the perception tuning search, tune_perception.py, whose outcome
# is written by hand into conf/perception/BACKEND.yaml (the sweep uses perception=BACKEND). Then:
# 2 protocol=paper: 3 operators x TRIALS x random, heuristic, proposed, oracle, on all cores
#   (resumable: run it again and only the missing trials run),
# 3 the report (tables, histogram, coverage curves) into experiments/paper-study/BACKEND/,
# 4 the oracle's trials as a LeRobot dataset in datasets/oracle-BACKEND (not committed).
set -euo pipefail
cd "$(dirname "$0")/../.."
bash scripts/setup.sh
backends=() trials='range(5)'
for arg in "$@"; do
  case "$arg" in sapien|pybullet) backends+=("$arg") ;; *) trials="$arg" ;; esac
done
[ ${#backends[@]} -gt 0 ] || backends=(sapien pybullet)
py=.venv/bin/python
for backend in "${backends[@]}"; do
  [ -f "conf/perception/$backend.yaml" ] || { echo "error: no conf/perception/$backend.yaml: run $py experiments/paper-study/tune_perception.py backend=$backend and write it" >&2; exit 2; }
  start=$(date +%s)
  $py -m flatten.run -m protocol=paper backend="$backend" perception="$backend" hydra/launcher=joblib \
      record.rerun=false "trial=$trials"
  echo "sweep $backend: $(( $(date +%s) - start )) s wall" | tee -a "experiments/paper-study/wall_times.txt"
  $py -m flatten.report "multirun/paper/$backend" out="experiments/paper-study/$backend"
  $py -m flatten.export "multirun/paper/$backend/oracle" out="datasets/oracle-$backend" overwrite=true
done
