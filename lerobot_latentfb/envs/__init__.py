"""Env configs and scripted experts (tasks). They never import the policy."""

from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig, make_fetch_push_env
from lerobot_latentfb.envs.writing import WritingEnvConfig  # noqa: F401  (registers --env.type=writing)

__all__ = ["FetchPushEnvConfig", "make_fetch_push_env"]
