"""lerobot-latentfb: the switching latent feedback controller policy as a LeRobot plugin.

Importing this package registers the `latentfb` policy type and the env types in `envs/`.
"""

import logging

# `make install` removes torchcodec on purpose (it cannot load without system FFmpeg), so LeRobot's warning that it
# falls back to pyav, printed once per process that imports its datasets, is noise in every command's output.
logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)

from lerobot_latentfb import envs  # noqa: E402, F401  (registers --env.type=fetch_push)
from lerobot_latentfb.configuration_latentfb import LatentFBConfig  # noqa: E402

__all__ = ["LatentFBConfig"]
