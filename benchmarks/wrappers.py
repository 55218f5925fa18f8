"""Coordinates check: PIP under ``VecNormalize`` against the same run without it, side by side.

For each seed, PIP with ``zoo_configs/pip.yml``'s settings for the task (``--dynamics`` overrides its dynamics model)
trains ``--steps`` steps twice: on ``make_vec_env(task)`` and on ``VecNormalize(make_vec_env(task), norm_obs=True,
norm_reward=False)``. Each is evaluated on ``--eval-episodes`` deterministic episodes from the same seeded starts (the
normalised run on a ``VecNormalize`` with its training statistics, frozen). With a learned model, the one-step error
of the normalised run's model is measured twice on held-out random transitions: given the environment's own
observations, and given the normalised observations the planner receives (through the policy's ``obs_to_tensor``),
both in the environment's units. Prints one JSON record per seed and a summary:

    python benchmarks/wrappers.py --task ContinuousGridWorld-v0 --dynamics perfect --seeds 3
    python benchmarks/wrappers.py --task ContinuousGridWorld-v0 --dynamics learned --seeds 3
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

CONF = Path(__file__).resolve().parents[1] / "zoo_configs" / "pip.yml"


def build(task: str, env, seed: int, dynamics: str | None):
    from sb3_pip import PIP
    from sb3_pip.experiments.hyperparams import model_kwargs, read_section

    section = read_section(CONF, task) if CONF.exists() else {}
    hyperparams = {"dynamics_model": dynamics} if dynamics else None
    policy, kwargs = model_kwargs(section, env.action_space, hyperparams)
    return PIP(policy, env, seed=seed, **kwargs)


def evaluate(model, env, seed: int, episodes: int) -> float:
    import numpy as np

    returns = []
    for episode in range(episodes):
        env.seed(100_000 + 1000 * seed + episode)
        obs, done, total = env.reset(), False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, dones, _ = env.step(action)
            total += float(reward[0])
            done = bool(dones[0])
        returns.append(total)
    return float(np.mean(returns))


def one_step_errors(model, task: str, normalizer, seed: int, n: int = 2000) -> dict:
    """The learned model's mean absolute one-step error on random transitions, given own and normalised inputs."""
    import gymnasium as gym
    import numpy as np
    import torch as th

    env = gym.make(task)
    obs_list, act_list, next_list = [], [], []
    obs, _ = env.reset(seed=seed + 12345)
    env.action_space.seed(seed + 12345)
    while len(obs_list) < n:
        action = env.action_space.sample()
        next_obs, _, terminated, truncated, _ = env.step(action)
        obs_list.append(obs), act_list.append(action), next_list.append(next_obs)
        obs = env.reset()[0] if terminated or truncated else next_obs
    obs, actions, nexts = (np.asarray(x, dtype=np.float32) for x in (obs_list, act_list, next_list))
    dynamics = model.policy.dynamics
    with th.no_grad():
        scaled = th.as_tensor(actions)
        own = dynamics(th.as_tensor(obs), scaled).numpy()
        planner_obs, _ = model.policy.obs_to_tensor(normalizer.normalize_obs(obs))
        through = dynamics(planner_obs, scaled).numpy()
    return {
        "one_step_error_own": float(np.abs(own - nexts).mean()),
        "one_step_error_planner": float(np.abs(through - nexts).mean()),
    }


def run(task: str, seed: int, steps: int, episodes: int, dynamics: str | None) -> dict:
    import sparse_envs  # noqa: F401
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    record: dict = {"task": task, "seed": seed, "steps": steps, "dynamics": dynamics or "pip.yml"}
    for name in ("plain", "vec_normalize"):
        env = make_vec_env(task, seed=seed)
        if name == "vec_normalize":
            env = VecNormalize(env, norm_obs=True, norm_reward=False)
        start = time.perf_counter()
        model = build(task, env, seed, dynamics).learn(steps)
        eval_env = make_vec_env(task, seed=seed)
        if name == "vec_normalize":
            eval_env = VecNormalize(eval_env, norm_obs=True, norm_reward=False, training=False)
            eval_env.obs_rms = env.obs_rms.copy()
        record[f"{name}_return"] = evaluate(model, eval_env, seed, episodes)
        record[f"{name}_s"] = round(time.perf_counter() - start, 1)
        if name == "vec_normalize" and model.policy.dynamics_is_trainable:
            record.update(one_step_errors(model, task, env, seed))
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="ContinuousGridWorld-v0")
    parser.add_argument("--dynamics", default=None, help="dynamics_model (default: pip.yml's)")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=None, help="training steps (default: pip.yml's n_timesteps)")
    parser.add_argument("--eval-episodes", type=int, default=20)
    args = parser.parse_args()
    from sb3_pip.experiments.hyperparams import read_section

    steps = args.steps or int(read_section(CONF, args.task)["n_timesteps"])
    records = []
    for seed in range(args.seeds):
        records.append(run(args.task, seed, steps, args.eval_episodes, args.dynamics))
        print(json.dumps(records[-1]), flush=True)
    import numpy as np

    summary = {
        "task": args.task,
        "dynamics": args.dynamics or "pip.yml",
        "seeds": args.seeds,
        "plain_return": float(np.mean([r["plain_return"] for r in records])),
        "vec_normalize_return": float(np.mean([r["vec_normalize_return"] for r in records])),
    }
    for key in ("one_step_error_own", "one_step_error_planner"):
        if key in records[0]:
            summary[key] = float(np.mean([r[key] for r in records]))
    print(json.dumps({"summary": summary}), flush=True)


if __name__ == "__main__":
    main()
