# The real RealSense camera: not tuned yet, so the paper-like defaults. Tune them on your own
# photographs (python -m flatten.perceive IMAGE, perception.gabor.wavelength=...) and write them here.
defaults:
  - default
  - _self_
