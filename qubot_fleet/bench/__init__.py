"""Benchmarks: every figure is printed beside a yardstick measured in the same run."""
