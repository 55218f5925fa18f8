"""Quick-start demo: train an agent briefly on ContinuousGridWorld-v0 and print its evaluation return.

python -m sb3_pip.demo               # PIP with a learned dynamics model
python -m sb3_pip.demo --algo td3    # SB3's TD3 through the RBF features
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise

import sb3_pip
from sb3_pip import PIP, RBFFeaturesExtractor

ENV_ID = "ContinuousGridWorld-v0"


def make_model(algo: str, seed: int):
    env = gym.make(ENV_ID)
    if algo == "pip":
        # the paper's grid-world settings (Table I), a critic update after every step
        return PIP(
            "MlpPolicy",
            env,
            learning_starts=500,
            dynamics_kwargs=dict(train_freq=0),  # the world model frozen after its first fit, as in the paper
            gradient_steps=-1,
            train_freq=(1, "episode"),
            policy_kwargs=dict(
                net_arch=[64, 64, 32],
                planner_kwargs=dict(n_particles=50, n_iterations=3, plan_length=10, c1=0.5, c2=0.5, w=0.3, n_neighbors=20),
            ),
            seed=seed,
        )
    if algo == "td3":
        return TD3(
            "MlpPolicy",
            env,
            learning_rate=1e-3,
            gamma=0.95,
            tau=0.05,
            policy_delay=2,
            target_policy_noise=0.0,
            action_noise=NormalActionNoise(0.0, 0.01 * 10),  # noise std in units of the [-1, 1] scaled action space
            policy_kwargs=dict(
                net_arch=[64, 64, 32],
                features_extractor_class=RBFFeaturesExtractor,
                features_extractor_kwargs=dict(n_centers=(10, 10)),
            ),
            seed=seed,
        )
    raise ValueError(f"--algo must be 'pip' or 'td3', got {algo!r}.")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=["pip", "td3"], default="pip", help="algorithm to train (default: pip)")
    parser.add_argument("--timesteps", type=int, default=3000, help="environment steps to train (default: 3000)")
    parser.add_argument("--eval-episodes", type=int, default=20, help="evaluation episodes (default: 20)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1: fastest for these small nets)")
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)

    start = time.perf_counter()
    model = make_model(args.algo, args.seed)
    model.learn(args.timesteps)
    train_s = time.perf_counter() - start
    eval_env = Monitor(gym.make(ENV_ID))
    eval_env.reset(seed=args.seed + 1000)
    mean, std = evaluate_policy(model, eval_env, n_eval_episodes=args.eval_episodes, deterministic=True)
    result = {
        "sb3_pip": sb3_pip.__version__,
        "algo": args.algo,
        "env": ENV_ID,
        "timesteps": args.timesteps,
        "eval_return_mean": round(float(mean), 3),
        "eval_return_std": round(float(std), 3),
        "optimum_mean_return": 13,
        "train_seconds": round(train_s, 1),
    }
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
