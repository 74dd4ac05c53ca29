"""How every report writes a seed-level interval, its verdict and its resolution (`evaluation/paired.py` computes
them), so that the FetchPush, study and multi-task reports say the same thing the same way."""

from collections.abc import Sequence
from typing import Any

from lerobot_latentfb.evaluation.paired import NO_INTERVAL

CAPPED = "none: a model stopped at the step cap"  # the verdict of a comparison with a model that had not plateaued
ONE_SEED = "[one seed]"  # in place of an interval: a trained arm with one seed has no seed-level interval
NOTE = (
    "Intervals: 95%, at the training-seed level (`evaluation/paired.py`: the crossed training seeds × episodes "
    "design, a t quantile with Satterthwaite's degrees of freedom, the seed term at min(T) − 1), so they are as "
    "wide as the seed-to-seed spread makes them; an arm with one training seed has none, and its comparisons no "
    "verdict. 'detectable': the AUC difference this design finds with 80% power. McNemar p-values, where shown, "
    "pool the seed pairs' episodes as if independent: a screen, never a verdict."
)


def points(x: float | None, signed: bool = False) -> str:
    """A fraction in percentage points (one decimal), signed for differences."""
    return "—" if x is None else f"{100 * x:+.1f}" if signed else f"{100 * x:.1f}"


def interval(value: float, low: float | None, high: float | None, signed: bool = False) -> str:
    """'value [low, high]' in points, or 'value [one seed]' where there is no seed-level interval."""
    if low is None or high is None:
        return f"{points(value, signed)} {ONE_SEED}"
    return f"{points(value, signed)} [{points(low, signed)}, {points(high, signed)}]"


def difference(d: dict[str, Any]) -> str:
    """A comparison row ({difference, low, high}) as a signed interval."""
    return interval(d["difference"], d["low"], d["high"], signed=True)


def tuning_decision(arm: str, reference: str, auc: dict[str, Any], capped: bool, missing: Sequence[int] = ()) -> str:
    """The seed-level tuning rule's line for one candidate arm against the shipped setting: adopt it only where the
    seed-level interval of its AUC gain lies above 0; otherwise the shipped setting stays. 'detectable' is shown
    beside it as the run's resolution, never as a threshold. No verdict where a model stopped at the step cap, and
    no decision while training seeds of the design are `missing` (the rule decides on the seeds set before the run,
    never on a part it happened to stop at)."""
    wins = auc["low"] is not None and auc["low"] > 0
    pick = f"adopt {arm}" if wins else f"keep {reference} (its interval does not lie above 0)"
    if capped:
        told = f"no verdict ({CAPPED})"
    elif missing:
        told = f"no decision (a partial run: seeds {list(missing)} not done)"
    else:
        told = pick
    return f"- {arm} − {reference}: AUC {difference(auc)}, detectable {detectable(auc)} → {told}"


def target_verdict(met: bool, capped_models: list[str], missing: Sequence[int] = ()) -> str:
    """A target's met / NOT met, or no verdict where a model the target reads stopped at its step cap or training
    seeds of the design are `missing` (a spread of the seeds a partial run happened to finish is no verdict)."""
    if capped_models:
        return f"{CAPPED} ({len(capped_models)} models, e.g. {capped_models[0]}): no verdict"
    if missing:
        return f"no verdict (a partial run: seeds {list(missing)} not done)"
    return "met" if met else "NOT met"


def verdict_of(d: dict[str, Any], capped: bool) -> str:
    """The comparison's verdict, or CAPPED where a model in it stopped at its step cap (a comparison then favours
    the faster learner, not the better head)."""
    return CAPPED if capped and d["verdict"] != NO_INTERVAL else d["verdict"]


def detectable(d: dict[str, Any]) -> str:
    """The AUC difference the comparison detects with 80% power, in points."""
    return "—" if d.get("detectable") is None else f"{100 * d['detectable']:.1f}"
