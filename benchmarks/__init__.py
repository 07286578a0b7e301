"""jaxslip's benchmarks, grouped by the question each answers; run one from the repository root as `python -m benchmarks.<group>.<script>` (benchmarks/README.md)."""
