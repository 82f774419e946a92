# folds family (beyond the paper, out of its table): One pick near an edge or a corner, folded over towards the middle: a flap (easy tasks).
name: folds_gentle
family: folds
picks: [1, 1]
lift_m: [0.04, 0.08]
carry_m: [0.05, 0.10]
pick_radius: 1.0
carry_spread_deg: 30
settle_s: 0.6
until_coverage: 0.94  # (see gentle.yaml)
more_moves: 8
