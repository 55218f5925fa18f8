"""Learning benchmark: PIP (learned and perfect dynamics model) on ContinuousGridWorld-v0.

Trains for ``--episodes`` episodes and ``--seeds`` seeds (in parallel processes with ``--jobs``) and prints one JSON
record per (model, seed) plus an aggregate per model: mean training return over the last 10% of episodes, a
noise-free evaluation (``deterministic=True``) from uniform starts (return and success rate), and wall-clock time.

    python benchmarks/learning.py --episodes 1000 --seeds 3 --jobs 2
    python benchmarks/learning.py --full-gridworld            # the paper's scale: 20,000 episodes, one seed

The settings are the paper's grid-world column of Table I (critic 64-64-32 over 10x10 RBF features, PSO P=50, I=3,
c1=c2=0.5, w=0.3, k=20, N=10) unless ``--planner default`` picks PIP's default PSO coefficients (c1=c2=1.4, w=0.7,
N=5). ``--gradient-steps`` critic updates follow each episode (the paper: 1).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

ENV_ID = "ContinuousGridWorld-v0"
#: the arguments of the command that each run gets as they are
RUN_SETTINGS = ("episodes", "planner", "gradient_steps", "learning_starts", "eval_episodes", "monitor_dir")
PLANNERS = {
    "paper": dict(n_particles=50, n_iterations=3, plan_length=10, c1=0.5, c2=0.5, w=0.3, n_neighbors=20),
    "default": dict(n_particles=50, n_iterations=3, plan_length=5, c1=1.4, c2=1.4, w=0.7, n_neighbors=20),
}


def run(config: dict) -> dict:
    import gymnasium as gym
    import torch as th
    from stable_baselines3.common.monitor import Monitor

    from sb3_pip import PIP

    th.set_num_threads(1)
    monitor_file = None
    if config.get("monitor_dir"):
        os.makedirs(config["monitor_dir"], exist_ok=True)
        monitor_file = os.path.join(config["monitor_dir"], f"{config['model']}_seed{config['seed']}")
    env = Monitor(gym.make(ENV_ID), filename=monitor_file)  # the CSV shows a long run's progress as it goes
    learned = config["model"] == "learned"
    model = PIP(
        "MlpPolicy",
        env,
        dynamics_model=config["model"],
        learning_starts=config["learning_starts"] if learned else 0,
        gradient_steps=config["gradient_steps"],
        buffer_size=150_000,
        dynamics_kwargs=dict(train_freq=0),  # Table I: the world model frozen after its first fit
        policy_kwargs=dict(net_arch=[64, 64, 32], planner_kwargs=PLANNERS[config["planner"]]),
        seed=config["seed"],
    )
    steps = config["episodes"] * 15
    start = time.perf_counter()
    model.learn(steps)
    train_s = time.perf_counter() - start
    returns = np.array(env.get_episode_rewards())
    tail = returns[-max(1, len(returns) // 10) :]
    ep_returns, successes = evaluate(model, config)
    first = np.flatnonzero(returns > 0)
    return {
        **config,
        "episodes_done": len(returns),
        "train_return_last10pct": float(tail.mean()),
        "eval_return": float(np.mean(ep_returns)),
        "eval_success_rate": float(np.mean(successes)),
        "first_rewarded_episode": int(first[0]) + 1 if len(first) else None,
        "wall_clock_s": round(train_s, 1),
        "returns_per_100_episodes": [round(float(r.mean()), 2) for r in np.array_split(returns, max(1, len(returns) // 100))],
    }


def evaluate(model, config: dict) -> tuple[list[float], list[bool]]:
    """Noise-free episodes from uniform starts: returns, and success (ended inside the goal, ``info["is_success"]``)."""
    import gymnasium as gym

    env = gym.make(ENV_ID)
    returns, successes = [], []
    for episode in range(config["eval_episodes"]):
        obs, _ = env.reset(seed=20_000 + 1000 * config["seed"] + episode)
        done, total, start = False, 0.0, np.ones(1, dtype=bool)
        while not done:
            # episode_start: the evaluation planner's warm start carries over within the episode, fresh at its start
            action, _ = model.predict(obs, episode_start=start, deterministic=True)
            start = np.zeros(1, dtype=bool)
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
        successes.append(bool(info["is_success"]))
    return returns, successes


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=1000, help="training episodes per run (default 1000)")
    parser.add_argument("--seeds", type=int, default=3, help="number of seeds (default 3)")
    parser.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    parser.add_argument("--models", nargs="+", default=["learned", "perfect"], choices=["learned", "perfect"])
    parser.add_argument("--planner", default="paper", choices=sorted(PLANNERS), help="PSO settings (default: paper)")
    parser.add_argument(
        "--gradient-steps", type=int, default=15, help="critic updates per episode (default 15, one per step; paper: 1)"
    )
    parser.add_argument("--learning-starts", type=int, default=600, help="random steps for the learned model (default 600)")
    parser.add_argument("--eval-episodes", type=int, default=50, help="evaluation episodes per run (default 50)")
    parser.add_argument("--full-gridworld", action="store_true", help="the paper's scale: 20,000 episodes, 1 seed")
    parser.add_argument("--monitor-dir", default=None, help="write each run's episodes to a Monitor CSV in this folder")
    args = parser.parse_args(argv)
    if args.full_gridworld:
        args.episodes, args.seeds = 20_000, 1
    # the settings every run shares, by their argument names
    shared = {name: getattr(args, name) for name in RUN_SETTINGS}
    configs = [dict(model=model, seed=seed, **shared) for model in args.models for seed in range(args.seeds)]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        records = list(pool.map(run, configs))
    summary = []
    for model in args.models:
        rows = [r for r in records if r["model"] == model]
        summary.append(
            {
                "model": model,
                "seeds": len(rows),
                "episodes": args.episodes,
                "train_return_last10pct_mean": float(np.mean([r["train_return_last10pct"] for r in rows])),
                "eval_return_mean": float(np.mean([r["eval_return"] for r in rows])),
                "eval_success_rate_mean": float(np.mean([r["eval_success_rate"] for r in rows])),
                "wall_clock_s_mean": float(np.mean([r["wall_clock_s"] for r in rows])),
            }
        )
    result = {"runs": records, "summary": summary, "argv": sys.argv[1:]}
    print(json.dumps(result, indent=1))
    return records


if __name__ == "__main__":
    main()
