"""Discovery shim: LeRobot imports this module (named like the distribution) to register the plugin."""

import lerobot_latentfb  # noqa: F401
