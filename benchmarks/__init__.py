"""Benchmarks of chester_qp: timing and comparison scripts that print markdown tables."""
