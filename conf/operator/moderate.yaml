# Three or four palm gestures of 6-10 cm on the table, tucks twice as often as each other
# gesture, and more while the towel still looks flat.
name: moderate
family: gestures
gestures: [3, 4]
kinds: [push, squeeze, drag, twist, tuck, tuck]
slide_m: [0.06, 0.10]
twist_deg: [20, 40]
settle_s: 0.6
until_coverage: 0.94  # (see gentle.yaml)
more_moves: 8
