"""Env configs and scripted experts (tasks). They never import the policy."""

from importlib.util import find_spec

from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig, make_fetch_push_env
from lerobot_latentfb.envs.lasa import LasaEnvConfig  # noqa: F401  (registers --env.type=lasa)
from lerobot_latentfb.envs.switching import SwitchingEnvConfig  # noqa: F401  (registers --env.type=switching)
from lerobot_latentfb.envs.writing import WritingEnvConfig  # noqa: F401  (registers --env.type=writing)

if find_spec("metaworld") is not None:  # the `sim` extra; without it --env.type=metaworld_state is unknown
    from lerobot_latentfb.envs.metaworld import MetaworldStateEnvConfig  # noqa: F401  (registers metaworld_state)

__all__ = ["FetchPushEnvConfig", "make_fetch_push_env"]
