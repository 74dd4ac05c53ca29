"""lerobot-latentfb: the switching latent feedback controller policy as a LeRobot plugin.

Importing this package registers the `latentfb` policy type and the env types in `envs/`.
"""

from lerobot_latentfb import envs  # noqa: F401  (registers --env.type=fetch_push)
from lerobot_latentfb.configuration_latentfb import LatentFBConfig

__all__ = ["LatentFBConfig"]
