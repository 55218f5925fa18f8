"""The headline call, measured: ``PIP("SparsePendulum-v0", seed=s).learn()`` with its default budget, then the swing-up.

For each seed, the library's defaults learn ``learn()``'s default 10,000 steps (100 episodes), then the model swings
up from ``--starts`` starts at rest spread evenly over the lower half (``theta`` from ``pi/2`` to ``3 pi/2``, one
episode of 100 steps each, ``deterministic=True``). A swing-up succeeds when the pendulum is balanced at the
episode's last step (``info["is_success"]``). Prints one JSON record per seed (success rate; the training step and
episode of the first reward, or ``None`` if training never found one; how many training episodes were rewarded;
seconds) and a summary:

    python benchmarks/headline.py --seeds 0 1 2 3 4

``--pip-kwargs`` (a JSON object) changes PIP's arguments, to measure a candidate default on the same call:

    python benchmarks/headline.py --seeds 0 1 2 --pip-kwargs '{"intrinsic_reward": 1.0}'
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from sb3_pip.experiments.arguments import json_object


def reward_tracker():
    """An SB3 callback recording the first rewarded training step and episode (1-based), and the rewarded episodes."""
    from stable_baselines3.common.callbacks import BaseCallback

    class RewardTracker(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.first_step: int | None = None
            self.first_episode: int | None = None
            self.episodes = 0
            self.rewarded_episodes = 0
            self._rewarded = False

        def _on_step(self) -> bool:
            rewarded = bool(np.any(np.asarray(self.locals["rewards"]) > 0))
            if rewarded and self.first_step is None:
                self.first_step, self.first_episode = self.num_timesteps, self.episodes + 1
            self._rewarded = self._rewarded or rewarded
            if np.any(self.locals["dones"]):
                self.episodes += 1
                self.rewarded_episodes += int(self._rewarded)
                self._rewarded = False
            return True

    return RewardTracker()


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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--starts", type=int, default=16)
    parser.add_argument("--pip-kwargs", type=json_object, default={}, metavar="JSON", help="PIP arguments (JSON object)")
    args = parser.parse_args(argv)
    import sparse_envs  # noqa: F401

    from sb3_pip import PIP

    rates = []
    for seed in args.seeds:
        start = time.perf_counter()
        tracker = reward_tracker()
        model = PIP("SparsePendulum-v0", seed=seed, **args.pip_kwargs).learn(callback=tracker)
        successes = swing_up_success(model, args.starts)
        rates.append(float(np.mean(successes)))
        record = dict(
            seed=seed,
            pip_kwargs=args.pip_kwargs,
            success_rate=rates[-1],
            successes=successes,
            first_reward_step=tracker.first_step,
            first_reward_episode=tracker.first_episode,
            rewarded_episodes=tracker.rewarded_episodes,
            episodes=tracker.episodes,
            seconds=round(time.perf_counter() - start, 1),
        )
        print(json.dumps(record), flush=True)
    summary = dict(seeds=args.seeds, success_rates=rates, worst=min(rates), seeds_at_90=sum(r >= 0.9 for r in rates))
    print(json.dumps({"summary": summary}), flush=True)


if __name__ == "__main__":
    main()
