"""Episodes, metrics, cases, planning one case, the benchmark and kernel timings."""
