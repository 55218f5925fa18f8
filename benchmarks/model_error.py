"""How far off PIP's learned dynamics model is after its random phase, per observation dimension.

PIP with its defaults (and ``--pip-kwargs``, a JSON object) learns ``--steps`` steps on ``--env`` (by default its
1,000 random steps and the model's first fit), then its model predicts fresh episodes of uniformly random actions
(``--episodes`` episodes of at most ``--horizon`` steps, the environment seeded from 1,000): the one-step error per
observation dimension, also relative to the spread of that dimension's true change (``null`` for a dimension that
never changes), and the error of open-loop predictions ``k`` steps ahead (``--k``) from each episode's first state
along its actions. One JSON object:

    python benchmarks/model_error.py --env InvertedDoublePendulum-v5
    python benchmarks/model_error.py --env Pendulum-v1 --k 1 5 10

The measurements are in docs/task_suite.md.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
import torch as th

from sb3_pip.experiments.arguments import json_object, positive


def random_episodes(env_id: str, episodes: int, horizon: int, seed: int = 1000) -> list[list[tuple[np.ndarray, ...]]]:
    """``episodes`` episodes of uniformly random actions, each a list of ``(obs, action, next_obs)``."""
    import gymnasium as gym

    env = gym.make(env_id)
    env.action_space.seed(seed)
    runs = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        run = []
        for _ in range(horizon):
            action = env.action_space.sample()
            next_obs, _, terminated, truncated, _ = env.step(action)
            run.append((np.asarray(obs, np.float32), np.asarray(action, np.float32), np.asarray(next_obs, np.float32)))
            obs = next_obs
            if terminated or truncated:
                break
        runs.append(run)
    env.close()
    return runs


def rounded(values: th.Tensor | np.ndarray) -> list[float]:
    return [round(float(v), 4) for v in np.asarray(values).ravel()]


@th.no_grad()
def model_errors(dynamics: Any, runs: list[list[tuple[np.ndarray, ...]]], ks: list[int]) -> dict[str, Any]:
    """One-step errors per dimension over every transition, and ``k``-step open-loop errors over the episodes that
    last ``k`` steps (an ensemble's prediction is the mean of its members')."""

    def predict(obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        out = dynamics(obs, actions)
        return out.mean(0) if getattr(dynamics, "is_ensemble", False) else out

    obs, actions, next_obs = (th.as_tensor(np.stack([step[i] for run in runs for step in run])) for i in range(3))
    error = predict(obs, actions) - next_obs
    rmse, spread = error.pow(2).mean(0).sqrt(), (next_obs - obs).std(0)
    result: dict[str, Any] = {
        "transitions": len(obs),
        "one_step_rmse": rounded(rmse),
        "true_change_std": rounded(spread),
        # None where the dimension never changes
        "one_step_rmse_relative": [
            None if s < 1e-6 else r for r, s in zip(rounded(rmse / spread.clamp_min(1e-6)), spread.tolist(), strict=True)
        ],
        "k_step_rmse": {},
    }
    for k in ks:
        long_enough = [run for run in runs if len(run) >= k]
        if not long_enough:
            continue
        state = th.as_tensor(np.stack([run[0][0] for run in long_enough]))
        for step in range(k):
            state = predict(state, th.as_tensor(np.stack([run[step][1] for run in long_enough])))
        truth = th.as_tensor(np.stack([run[k - 1][2] for run in long_enough]))
        result["k_step_rmse"][str(k)] = {"episodes": len(long_enough), "rmse": rounded((state - truth).pow(2).mean(0).sqrt())}
    return result


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="InvertedDoublePendulum-v5")
    parser.add_argument(
        "--steps",
        type=positive(int),
        default=1001,
        help="PIP's training steps before the test (default: its random phase and first fit)",
    )
    parser.add_argument("--episodes", type=positive(int), default=200)
    parser.add_argument("--horizon", type=positive(int), default=30)
    parser.add_argument("--k", type=positive(int), nargs="+", default=[1, 3, 5])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pip-kwargs", type=json_object, default={}, metavar="JSON", help="PIP arguments (JSON object)")
    args = parser.parse_args(argv)
    import sparse_envs  # noqa: F401  (the project's environment ids)

    from sb3_pip import PIP

    model = PIP("MlpPolicy", args.env, seed=args.seed, **args.pip_kwargs)
    model.learn(args.steps)
    result = {"env": args.env, "steps": int(model.num_timesteps), "seed": args.seed, "pip_kwargs": args.pip_kwargs}
    result.update(model_errors(model.policy.dynamics, random_episodes(args.env, args.episodes, args.horizon), args.k))
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
