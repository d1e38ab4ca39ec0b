"""Benchmarks (``python -m l2b_nav bench``); performance is measured here, never in tests."""
