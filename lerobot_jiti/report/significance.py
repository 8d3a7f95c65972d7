"""Confidence intervals and paired tests for comparing policy variants on the same evaluation episodes.

Variants are evaluated on paired episodes (same task, same LIBERO init state, same seed), so a difference in
success between two variants is tested with McNemar's exact test on the discordant pairs, and each rate is
reported with a Wilson score interval (well behaved at 0 % and 100 %, unlike the normal approximation).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence

Z_95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion, as fractions in [0, 1]."""
    if n <= 0:
        raise ValueError("a rate needs at least one episode")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be within 0..{n}, got {successes}")
    p = successes / n
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def mcnemar_exact(first: Sequence[bool], second: Sequence[bool]) -> dict:
    """McNemar's exact two-sided test on paired binary outcomes.

    Returns the discordant counts (`first_only`: first succeeded and second failed; `second_only`: the
    reverse) and the p-value of "both variants succeed equally often" (binomial, p = 1/2, over the
    discordant pairs; 1.0 when there are none).
    """
    if len(first) != len(second):
        raise ValueError(f"paired outcomes must have the same length ({len(first)} vs {len(second)})")
    first_only = sum(bool(a) and not bool(b) for a, b in zip(first, second, strict=True))
    second_only = sum(bool(b) and not bool(a) for a, b in zip(first, second, strict=True))
    discordant = first_only + second_only
    if discordant == 0:
        p_value = 1.0
    else:
        tail = sum(math.comb(discordant, i) for i in range(min(first_only, second_only) + 1)) / 2**discordant
        p_value = min(1.0, 2 * tail)
    return {"pairs": len(first), "first_only": first_only, "second_only": second_only, "p_value": p_value}


def episode_keys(records: Iterable[dict]) -> list[tuple]:
    """(task, init_state, occurrence) per env record: the same key means the same evaluation episode."""
    seen: Counter = Counter()
    keys = []
    for record in records:
        base = (record["task"], record.get("init_state"))
        keys.append((*base, seen[base]))
        seen[base] += 1
    return keys


def pair_outcomes(first: list[dict], second: list[dict], metric: str) -> tuple[list[bool], list[bool]]:
    """Outcomes (`metric`, e.g. "elegant_success") of the episodes both runs evaluated, in the same order."""
    by_key_first = dict(zip(episode_keys(first), first, strict=True))
    by_key_second = dict(zip(episode_keys(second), second, strict=True))
    shared = sorted(set(by_key_first) & set(by_key_second), key=str)
    if not shared:
        raise ValueError("the two runs share no evaluation episode (same task and init state): they are not paired")
    return [bool(by_key_first[k][metric]) for k in shared], [bool(by_key_second[k][metric]) for k in shared]

