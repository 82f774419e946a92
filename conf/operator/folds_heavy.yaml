# folds family (beyond the paper, out of its table): Three or four picks, higher, folded over the middle: a crumpled cloth (hard tasks).
name: folds_heavy
family: folds
picks: [3, 4]
lift_m: [0.08, 0.14]
carry_m: [0.05, 0.11]
pick_radius: 0.9
carry_spread_deg: 60
settle_s: 0.6
until_coverage: 0.94  # (see gentle.yaml)
more_moves: 8
