"""Benchmark scripts (not installed); run each as a script: ``python benchmarks/env.py``."""
