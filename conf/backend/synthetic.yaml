# No simulator: a drawn quadrilateral towel (flatten.synthetic's images) that each press-and-drag
# grows back towards its flat shape, for a first trial and the tests (backends/synthetic/).
name: synthetic
size: 240             # image width and height (px)
seed: 0               # the camera's noise
gain: 0.6             # the share of the missing coverage a press-and-drag gives back
wrinkled_scale: 0.8   # the towel's size after wrinkling, of the flat one's (drawn +-5 %)
mesh: true            # offer a ground truth (the oracle needs it)
mesh_n: 6             # the ground-truth mesh's vertices a side
