"""Benchmark scripts (not installed); run each from the repository root as a module:
``python -m benchmarks.env``."""
