# A sweep on Ray (this machine, or a running cluster): one remote task per trial.
# Needs the extra, in its own environment (it conflicts with the joblib launcher's
# cloudpickle):  pip install -e ".[ray]"
#   python -m flatten.run -m hydra/launcher=ray_cluster hydra.sweep.dir=multirun/paper \
#       method=proposed,random trial='range(0,20)'
#   ... hydra.launcher.ray.init.address=auto     # join the cluster `ray start` made
defaults:
  - ray
  - _self_

ray:
  init:
    address: null        # null: start Ray on this machine; auto or ray://HOST:10001: a cluster
  remote:
    num_cpus: 2          # per trial: Warp's cloth kernels + SAPIEN's CPU renderer
    max_retries: 1
