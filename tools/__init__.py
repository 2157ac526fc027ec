"""Tools: benchmarks, log replay and the paper's experiments."""
