"""What the Reward Validation Viewer plots: per-frame rewards and Monte-Carlo returns, per episode and overall.

Rewards come from the segments exactly as `lerobot-jiti-annotate` will write them (`segment` or `binary`
scheme, `data/segments.py`), returns from the critic's own definition (`critic/returns.py`), so what the
viewer shows is what Cal-QL will be calibrated against.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from lerobot_jiti.critic.returns import monte_carlo_returns
from lerobot_jiti.data import segments as seg
from lerobot_jiti.data.annotate import SCHEMES


def check_settings(gamma: float, scheme: str) -> None:
    if not 0.0 < gamma <= 1.0:
        raise ValueError(f"gamma must be in (0, 1], got {gamma}")
    if scheme not in SCHEMES:
        raise ValueError(f"reward scheme must be one of {list(SCHEMES)}, got {scheme!r}")


def episode_return(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """(T,) MC return of every frame of one episode."""
    return monte_carlo_returns(rewards, np.zeros(len(rewards), dtype=np.int64), gamma)


def episode_curves(segments: list[seg.Segment], lengths: dict[int, int], episode: int, gamma: float,
                   scheme: str, stored: np.ndarray | None = None) -> dict:
    """Reward and return per frame of `episode` (and of the dataset's stored reward column, if given)."""
    check_settings(gamma, scheme)
    rewards = seg.scheme_rewards([s for s in segments if s.episode == episode], {episode: lengths[episode]},
                                 scheme)[episode]
    curves = {"reward": rewards.tolist(), "mc_return": episode_return(rewards, gamma).tolist()}
    if stored is not None:
        curves["stored_reward"] = stored.astype(float).tolist()
        curves["stored_mc_return"] = episode_return(stored, gamma).tolist()
    return curves


def dataset_summary(segments: list[seg.Segment], lengths: dict[int, int], tasks: dict[int, str], gamma: float,
                    scheme: str) -> dict:
    """Per-episode labelling state and return at the first frame, and dataset totals."""
    check_settings(gamma, scheme)
    rewards = seg.scheme_rewards(segments, lengths, scheme)
    rows = []
    for episode in sorted(lengths):
        own = [s for s in segments if s.episode == episode]
        rows.append({
            "episode": episode,
            "length": lengths[episode],
            "task": tasks.get(episode, ""),
            "labelled": bool(own),
            "elegant_segments": sum(s.label == "elegant" for s in own),
            "violations": sum(s.label == "violation" for s in own),
            "rewarded_frames": int((rewards[episode] > 0).sum()),
            "return_at_start": float(episode_return(rewards[episode], gamma)[0]) if lengths[episode] else 0.0,
        })
    total_frames = sum(lengths.values())
    rewarded = sum(row["rewarded_frames"] for row in rows)
    return {
        "episodes": rows,
        "totals": {
            "episodes": len(rows),
            "labelled_episodes": sum(row["labelled"] for row in rows),
            "elegant_episodes": sum(row["elegant_segments"] > 0 for row in rows),
            "frames": total_frames,
            "rewarded_frames": rewarded,
            "rewarded_fraction": rewarded / total_frames if total_frames else 0.0,
            "violations_by_criterion": dict(Counter(s.criterion or "(none)" for s in segments
                                                    if s.label == "violation")),
            "gamma": gamma,
            "reward_scheme": scheme,
        },
    }
