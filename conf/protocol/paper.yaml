# The paper's protocol: at most 20 press-and-drag steps, stop when R = F / C > 0.99.
name: paper
max_steps: 20
drag_distance_m: 0.08
flat_threshold: 0.99
