# python -m flatten.run [backend=sapien] [method=proposed] [operator=moderate] [protocol=paper] [trial=0]
defaults:
  - backend: sapien
  - method: proposed
  - operator: moderate
  - protocol: paper
  - perception: default
  - _self_

trial: 0
seed: null            # null: derived from the operator's name and the trial number
strip: true           # write steps.png, the decision image of every step
calibration: ground_truth   # or file:PATH/hand_eye.yaml from python -m flatten.calibrate

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${backend.name}_${method.name}_${operator.name}_t${trial}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${backend.name}/${method.name}/${operator.name}/trial_${trial}
  job:
    chdir: false
