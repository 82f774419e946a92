# python -m flatten.run [backend=sapien] [method=proposed] [operator=moderate] [protocol=paper] [trial=0]
defaults:
  - backend: sapien
  - cloth: towel      # the cloth a simulated workcell lays on its table (conf/cloth/: towel, cotton)
  - method: proposed
  - operator: moderate
  - protocol: paper
  - perception: ${backend}   # each camera's own tuned settings (perception=default: the paper-like ones)
  - _self_

trial: 0
seed: null            # null: derived from the operator's name and the trial number
strip: true           # write steps.png: the image of every decision, with the R it was made at
calibration: ground_truth   # or file:PATH/hand_eye.yaml from python -m flatten.calibrate
resume: true          # in a sweep, skip a job whose results.json is complete for the same config
verbose: true         # a line per stage on stderr (false: only the JSON line at the end)

record:               # recordings of every trial, beside results.json (flatten/record/)
  rerun: true         # trial.rrd for the Rerun viewer
  mcap: true          # trial.mcap, foxglove.* schemas (Foxglove), the source of flatten.export
  rerun_connect: null # also stream to a running viewer: host:port, a rerun+http:// URL, or true
  jpeg_quality: 90    # of the camera and overlay images in both files
  depth: false        # also record the depth image (16-bit mm, ~1 MB per capture)
  mesh: true          # the cloth mesh, where the backend has it (simulation)
  video: true         # trial.mp4: every capture in order, 2 a second, the decision drawn on those decided on

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${backend.name}_${method.name}_${operator.name}_t${trial}
  sweep:
    # One fixed tree, so that running the same sweep again resumes it (resume: true).
    dir: multirun
    subdir: ${protocol.name}/${backend.name}/${method.name}/${operator.name}/trial_${trial}
  job:
    chdir: false
  callbacks:
    sweep_summary:    # at a sweep's end: its table on stdout and in summary.md / summary.csv (flatten/cli/sweep.py)
      _target_: flatten.cli.sweep.SweepSummary
