"""Harnesses behind the tests and `make bench`: generated scenes and scenarios, the
evaluations of imitation, inverse planning, perception and smoothness, and the benchmark
table."""
