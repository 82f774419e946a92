# Simulation only, privileged: reads the cloth mesh and drags the patch that most reduces
# the distance to the flat cloth (the demonstrator for learning; an upper reference).
name: oracle
params:
  influence_radius_m: 0.04
  min_error_m: 0.01
  candidates: 80
  tries: 20
  recentre: 0.5
