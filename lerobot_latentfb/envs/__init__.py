"""Env configs and scripted experts (tasks). They never import the policy."""

from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig, make_fetch_push_env

__all__ = ["FetchPushEnvConfig", "make_fetch_push_env"]
