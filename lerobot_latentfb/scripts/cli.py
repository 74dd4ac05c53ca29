"""Shared command-line plumbing of the latentfb-* commands."""

import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import datasets
import draccus
from lerobot.utils.import_utils import register_third_party_plugins

from lerobot_latentfb.errors import LatentFBError


def parse[T](config_class: type[T], args: list[str]) -> T:
    """draccus parse that re-raises a LatentFBError from a config's __post_init__ as it is (draccus would
    wrap it in a DecodingError and hide the fix)."""
    try:
        return draccus.parse(config_class, args=args)
    except draccus.utils.DecodingError as err:
        cause = err.__cause__ or err.__context__
        while cause is not None and not isinstance(cause, LatentFBError):
            cause = cause.__cause__ or cause.__context__
        if cause is None:
            raise
        raise cause from None


def guarded(run: Callable[[], object]) -> None:
    """Run a command's body; a bad input (LatentFBError) exits with one `error:` line, no traceback."""
    try:
        run()
    except LatentFBError as e:
        sys.exit(f"error: {e}")


def report_main[T](config_class: type[T], run: Callable[[T], dict[str, Path]], argv: list[str] | None) -> None:
    """Parse flags, run, print the markdown report; a bad input exits with one line, no traceback."""
    datasets.disable_progress_bars()

    def body() -> None:
        paths = run(parse(config_class, sys.argv[1:] if argv is None else argv))
        print(paths["md"].read_text())
        print("wrote " + ", ".join(str(p) for p in paths.values()))

    guarded(body)


def lerobot_main(run: Callable[[], object]) -> None:
    """Entry point of a `@parser.wrap()` command: log, import other LeRobot plugins (their policy and
    env types), run; a bad input exits with one line, no traceback."""
    logging.basicConfig(level=logging.INFO)
    register_third_party_plugins()
    guarded(run)


def report(result: dict[str, Any], write: Callable[[dict[str, Any], Path], dict[str, Path]], output_dir: Path) -> dict:
    """Write a command's report files, log them, print the markdown; returns `result`."""
    paths = write(result, output_dir)
    logging.info("Wrote %s", ", ".join(str(p) for p in paths.values()))
    print(paths["md"].read_text())
    return result
