"""SPH physics: kernels, equations, neighbour search, particles and rigid bodies (numba)."""
