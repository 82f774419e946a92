# folds family (beyond the paper, out of its table): Two picks, each folded towards the middle: overlapping folds and wrinkles.
name: folds_moderate
family: folds
picks: [2, 2]
lift_m: [0.05, 0.10]
carry_m: [0.05, 0.12]
pick_radius: 0.9
carry_spread_deg: 45
settle_s: 0.6
until_coverage: 0.94  # (see gentle.yaml)
more_moves: 8
