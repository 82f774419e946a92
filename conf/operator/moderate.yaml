# Two picks anywhere: folds and a few wrinkles.
name: moderate
picks: [2, 2]
lift_m: [0.05, 0.10]
carry_m: [0.04, 0.10]
pick_radius: 0.9
settle_s: 0.6
