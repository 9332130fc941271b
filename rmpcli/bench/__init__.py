"""Benchmarks behind ``rmp bench`` (numbers go to docs/benchmarks/, never into tests)."""
