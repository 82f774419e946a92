# Four or five palm gestures of 7-12 cm, half of them tucks, and more while the towel still
# looks flat (hard tasks).
name: heavy
family: gestures
gestures: [4, 5]
kinds: [push, squeeze, drag, twist, tuck, tuck, tuck, tuck]
slide_m: [0.07, 0.12]
twist_deg: [30, 50]  # a wrist turns a flat palm by about 45 deg
settle_s: 0.6
until_coverage: 0.94  # (see gentle.yaml)
more_moves: 8
