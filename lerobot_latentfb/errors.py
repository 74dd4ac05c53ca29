"""One error format for every bad input: which key, what was expected, what was found, how to fix it."""


class LatentFBError(Exception):
    """Raised for bad user input: shapes, features, stats, config values, checkpoints, env settings.

    Deliberately not a ValueError: draccus (LeRobot's CLI parser) swallows ValueErrors raised in a
    config's __post_init__ and prints only "Could not decode the value", hiding the fix from the user.
    """

    def __init__(self, key: str, expected: str, found: str, fix: str):
        self.key, self.expected, self.found, self.fix = key, expected, found, fix
        super().__init__(f"{key}: expected {expected}, found {found}. Fix: {fix}")
