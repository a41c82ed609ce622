"""Simulation and rendering: sign sequences, sign images, floor plans and street grids for
tests, training and benchmarks. The runtime never imports this package."""
