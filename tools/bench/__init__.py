"""Benchmarks that print figures (make bench) and the round-trip trace tool."""
