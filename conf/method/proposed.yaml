# The paper's method: most wrinkled block, an outward neighbour, its stretching direction.
name: proposed
params: {}
