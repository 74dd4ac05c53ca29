"""Statistics for success rates: Wilson score intervals and the robustness AUC of the paper."""

import math
from collections.abc import Sequence


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion.

    Unlike the normal (Wald) interval it stays inside [0, 1] and is not degenerate at 0 or n successes,
    which matters for the small episode counts of simulated evaluations.

    Args:
        successes: number of successful episodes, 0 ≤ successes ≤ n.
        n: number of episodes, n ≥ 1.
        z: standard-normal quantile (1.96 gives a 95% interval).

    Returns:
        (low, high) as fractions in [0, 1].
    """
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n and n >= 1, got successes={successes}, n={n}")
    p = successes / n
    denom = 1 + z**2 / n
    center = (p + z**2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
    # Clamp float round-off (e.g. 1.0000000000000002 at successes == n).
    return max(0.0, center - half), min(1.0, center + half)


def robustness_auc(scales: Sequence[float], success: Sequence[float]) -> float:
    """Normalised area under the success-vs-noise-scale curve (the paper's robustness AUC).

    The trapezoid area over [min(scales), max(scales)] divided by that range, so the result is in the
    units of `success` (a fraction in [0, 1] or a percentage) and equals the success rate for a flat curve.

    Args:
        scales: noise scales, strictly increasing, at least two.
        success: success rate at each scale.
    """
    if len(scales) != len(success) or len(scales) < 2:
        raise ValueError(f"need >= 2 scales and one success value per scale, got {len(scales)}/{len(success)}")
    if any(b <= a for a, b in zip(scales, scales[1:], strict=False)):
        raise ValueError(f"scales must be strictly increasing, got {list(scales)}")
    area = sum(
        (x1 - x0) * (y0 + y1) / 2 for x0, x1, y0, y1 in zip(scales, scales[1:], success, success[1:], strict=False)
    )
    return area / (scales[-1] - scales[0])
