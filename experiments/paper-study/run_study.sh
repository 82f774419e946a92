#!/usr/bin/env bash
# The paper's study in simulation, on the towel, end to end, for each backend named (default: both):
#   bash experiments/paper-study/run_study.sh [sapien] [pybullet] [folds] [TRIALS]
# (TRIALS: a Hydra sweep value, default 'range(5)'; folds: also the folds family, its own table).
# Per backend:
# 1 protocol=paper: 3 operators x TRIALS x random, heuristic, proposed, oracle, on all cores
#   (resumable: run it again and only the missing trials run), into multirun/towel/,
# 2 the report (tables, histogram, coverage curves) into experiments/paper-study/towel/BACKEND/,
#   and the trials' results.json (what the report and the README's tables read) into its trials/,
# 3 what the operators leave on trials 100-107 (apart from the study's): initial R and pictures,
# 4 the oracle's trials as a LeRobot dataset in datasets/oracle-BACKEND (not committed),
# then the README's tables from the reports (readme_tables.py).
# Perception: conf/perception/BACKEND.yaml as tuned on the first study's cloth (tune_perception.py).
set -euo pipefail
cd "$(dirname "$0")/../.."
bash scripts/setup.sh
backends=() trials='range(5)' folds=false
for arg in "$@"; do
  case "$arg" in sapien|pybullet) backends+=("$arg") ;; folds) folds=true ;; *) trials="$arg" ;; esac
done
[ ${#backends[@]} -gt 0 ] || backends=(sapien pybullet)
py=.venv/bin/python
here=experiments/paper-study/towel
mkdir -p "$here"
tables=()
keep_results() {  # keep_results SWEEP DEST: every results.json under SWEEP, at its path, into DEST
  local dest; dest=$(realpath -m "$2"); mkdir -p "$dest"
  (cd "$1" && find . -name results.json -exec cp --parents {} "$dest/" \;)
}
for backend in "${backends[@]}"; do
  start=$(date +%s)
  $py -m flatten.run -m protocol=paper backend="$backend" hydra/launcher=joblib record.rerun=false \
      hydra.sweep.dir=multirun/towel "trial=$trials"
  echo "sweep $backend: $(( $(date +%s) - start )) s wall" | tee -a "$here/wall_times.txt"
  $py -m flatten.report "multirun/towel/paper/$backend" out="$here/$backend"
  keep_results "multirun/towel/paper/$backend" "$here/$backend/trials"
  tables+=("$backend=$here/$backend:$here/$backend/trials")
  if $folds; then
    start=$(date +%s)
    $py -m flatten.run -m protocol=paper backend="$backend" hydra/launcher=joblib record.rerun=false \
        hydra.sweep.dir=multirun/towel-folds operator=folds_gentle,folds_moderate,folds_heavy "trial=$trials"
    echo "sweep $backend folds: $(( $(date +%s) - start )) s wall" | tee -a "$here/wall_times.txt"
    $py -m flatten.report "multirun/towel-folds/paper/$backend" out="$here/$backend-folds"
    keep_results "multirun/towel-folds/paper/$backend" "$here/$backend-folds/trials"
    tables+=("$backend-folds=$here/$backend-folds:$here/$backend-folds/trials")
  fi
  # (after the sweeps: these rewrite tracked files, which would mark the sweep's trials dirty)
  $py -m flatten.bench wrinkles backend="$backend" trials=8 first_trial=100 out="$here/wrinkles-$backend" \
      | tee "$here/wrinkles_$backend.jsonl"
  cp "$here/wrinkles-$backend/${backend}_initial_states.png" "$here/"
  rm -rf "$here/wrinkles-$backend"
  $py -m flatten.export "multirun/towel/paper/$backend/oracle" out="datasets/oracle-$backend" overwrite=true
done
$py experiments/paper-study/readme_tables.py experiments/paper-study/README.md "${tables[@]}"
