# A uniformly drawn cloth pixel, dragged away from the centre of mass.
name: random
params: {}
