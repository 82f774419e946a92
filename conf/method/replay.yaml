# The actions of an earlier trial, one per step: a results.json, a JSON list of
# {pixel, direction}, or a dataset from python -m flatten.export (LeRobot directory or HDF5).
name: replay
params:
  source: ""            # required; relative to the current directory
  episode: 0            # which episode of an exported dataset
