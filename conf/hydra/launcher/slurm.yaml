# A sweep on a SLURM cluster through submitit: each trial is one task of a job array.
# Needs the extra:  pip install -e ".[slurm]"
#   python -m flatten.run -m hydra/launcher=slurm hydra.launcher.partition=cpu \
#       hydra.sweep.dir=multirun/paper method=proposed,random,heuristic trial='range(0,20)'
# Every key of hydra_submitit_launcher's SlurmQueueConf can be overridden the same way
# (account, qos, constraint, additional_parameters, setup, ...).
defaults:
  - submitit_slurm
  - _self_

timeout_min: 30          # a paper-protocol trial takes a few minutes on 2 CPU cores
cpus_per_task: 2         # Warp's cloth kernels + SAPIEN's CPU renderer
mem_gb: 8
nodes: 1
tasks_per_node: 1
array_parallelism: 64    # trials running at once
max_num_timeout: 1       # a pre-empted trial is requeued once (resume skips finished ones)
