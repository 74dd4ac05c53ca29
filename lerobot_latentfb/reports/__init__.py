"""Report writers and plots: markdown + JSON + PNG from results the evaluators and benchmarks computed."""
