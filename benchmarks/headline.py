"""The headline call, measured: ``PIP("SparsePendulum-v0", seed=s).learn()`` with its default budget, then the swing-up.

For each seed, the library's defaults learn ``learn()``'s default 10,000 steps (100 episodes), then the model swings
up from ``--starts`` starts at rest spread evenly over the lower half (``theta`` from ``pi/2`` to ``3 pi/2``, one
episode of 100 steps each, ``deterministic=True``). A swing-up succeeds when the pendulum is balanced at the
episode's last step (``info["is_success"]``). Prints one JSON record per seed (success rate, seconds) and a summary:

    python benchmarks/headline.py --seeds 0 1 2 3 4
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def swing_up_success(model, starts: int) -> list[bool]:
    """Whether each start at rest over the lower half ends balanced."""
    import gymnasium as gym

    env = gym.make("SparsePendulum-v0")
    results = []
    for theta in np.linspace(np.pi / 2, 3 * np.pi / 2, starts):
        obs, _ = env.reset(options={"state": (float(theta), 0.0)})
        done, info = False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        results.append(bool(info["is_success"]))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--starts", type=int, default=16)
    args = parser.parse_args()
    import sparse_envs  # noqa: F401

    from sb3_pip import PIP

    rates = []
    for seed in args.seeds:
        start = time.perf_counter()
        model = PIP("SparsePendulum-v0", seed=seed).learn()
        successes = swing_up_success(model, args.starts)
        rates.append(float(np.mean(successes)))
        record = dict(seed=seed, success_rate=rates[-1], successes=successes, seconds=round(time.perf_counter() - start, 1))
        print(json.dumps(record), flush=True)
    summary = dict(seeds=args.seeds, success_rates=rates, worst=min(rates), seeds_at_90=sum(r >= 0.9 for r in rates))
    print(json.dumps({"summary": summary}), flush=True)


if __name__ == "__main__":
    main()
