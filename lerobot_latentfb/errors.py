"""One error format for every bad input: which key, what was expected, what was found, how to fix it."""


class LatentFBError(ValueError):
    """Raised for bad user input: shapes, features, stats, config values, checkpoints, env settings."""

    def __init__(self, key: str, expected: str, found: str, fix: str):
        self.key, self.expected, self.found, self.fix = key, expected, found, fix
        super().__init__(f"{key}: expected {expected}, found {found}. Fix: {fix}")
