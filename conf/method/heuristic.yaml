# A corner of the cloth's outline, pressed a little inside, dragged away from the centre of mass.
name: heuristic
params:
  max_corners: 12
  quality: 0.1
  min_distance_px: 30.0
  window_px: 15
  inset_px: 10.0
