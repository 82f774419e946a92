# A person at the real cell (backend=real): the prompts of step 3 spell out this style's
# seeded picks for them to make by hand; on a simulator it crumples like `folds_moderate`.
name: alex
family: folds
picks: [2, 2]
lift_m: [0.05, 0.10]
carry_m: [0.04, 0.10]
pick_radius: 0.9
settle_s: 0.6
until_coverage: 0.94  # (see gentle.yaml)
more_moves: 8
