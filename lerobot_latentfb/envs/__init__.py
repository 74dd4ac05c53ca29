"""Env configs and scripted experts (tasks). They never import the policy."""
