# The paper's "make some wrinkles", lightly: two or three palm gestures of 5-9 cm on the table
# (push, squeeze, drag, twist, tuck; flatten/operators.py), and more while the towel still
# looks flat (easy tasks).
name: gentle
family: gestures
gestures: [2, 3]
slide_m: [0.05, 0.09]
twist_deg: [15, 30]
settle_s: 0.6
# a person goes on until the towel, at rest, covers less than 0.94 of its flat area (the
# protocol's 0.95, less the camera's +0.005 reading over the mesh, twice)
until_coverage: 0.94
more_moves: 8
