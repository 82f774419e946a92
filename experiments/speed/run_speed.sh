#!/usr/bin/env bash
# Where a trial's time goes, on both engines, at the checked-out commit: the default paper
# trial (proposed, moderate, trial 0) with a fixed horizon, one core each, one after the other
# (run it on a quiet machine: the figures are wall seconds), then the tables: README.md's (each
# engine's newest run) and history.md's (every run kept here):
#   bash experiments/speed/run_speed.sh
# The `before-1393ba3` files are the same bench run on commit 1393ba3 (before issue 17), with
# flatten/benchmarks/stage_clock.py, flatten/benchmarks/trial.py, flatten/bench.py and run_job's `clock`
# argument copied into that checkout.
set -euo pipefail
cd "$(dirname "$0")/../.."
py=.venv/bin/python
commit=$(git rev-parse --short HEAD)
for backend in sapien pybullet; do
  $py -m flatten.bench trial backend="$backend" protocol.stop_at_flat=false protocol.on_unreachable=next \
      | tee "experiments/speed/$backend-$commit.jsonl"
done
$py experiments/speed/speed_table.py --current experiments/speed/README.md experiments/speed/*.jsonl
$py experiments/speed/speed_table.py experiments/speed/history.md experiments/speed/*.jsonl
