"""Evaluation: noise wrappers, robustness sweeps, statistics. Composes envs and policies."""
