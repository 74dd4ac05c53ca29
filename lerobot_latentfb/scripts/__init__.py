"""Thin draccus entry points for the latentfb-* commands."""
