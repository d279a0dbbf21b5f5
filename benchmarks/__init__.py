"""Benchmark scripts: print a table, write bench-out/*.json; never run as tests."""
