# The synthetic camera (240 x 240): the paper-like settings of default.yaml.
defaults:
  - default
  - _self_
