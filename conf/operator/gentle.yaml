# One pick near an edge or corner, a low lift: folds a flap over (easy tasks).
name: gentle
picks: [1, 1]
lift_m: [0.04, 0.08]
carry_m: [0.04, 0.09]
pick_radius: 1.0
settle_s: 0.6
