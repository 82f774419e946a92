# Three or four higher picks: a crumpled cloth (hard tasks).
name: heavy
picks: [3, 4]
lift_m: [0.08, 0.15]
carry_m: [0.05, 0.12]
pick_radius: 0.8
settle_s: 0.6
