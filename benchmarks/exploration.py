"""Exploration benchmark: when does PIP first find the sparse reward, with and without an exploration bonus?

For each (variant, environment, seed) PIP trains for ``--steps`` environment steps with its library defaults plus the
variant's settings, and the record holds the training episode (and step) of the first rewarded transition (a reward
above the environment's threshold: MountainCarContinuous-v0 pays +100 at the flag, SparsePendulum-v0 pays 1 for
balancing), the number of rewarded episodes, and a deterministic evaluation at the end (SB3's ``evaluate_policy``).

Variants (``--variants``):

* ``learned``           PIP's defaults: one learned MLP dynamics model, kept learning online.
* ``ensemble``          a 5-member ensemble (``dynamics_model="ensemble"``), values averaged over the members.
* ``bonus-<beta>``      the ensemble plus the optimism bonus ``exploration_bonus=<beta>`` in the plan score while
  training (each predicted step's value gains beta times the members' disagreement), e.g. ``bonus-1``.
* ``rnd-<beta>``        one learned model, and the intrinsic reward ``intrinsic_reward=<beta>``: the critic learns
  each transition's reward plus beta times the novelty of its next observation (random network distillation), e.g.
  ``rnd-1``.

Each run writes ``<variant>__<env>__seed<k>.json`` into ``--out`` and is reused when it exists (``--force`` reruns).
``summary.json`` (also printed) aggregates per (variant, environment). Each process uses one torch thread:

    python benchmarks/exploration.py --envs MountainCarContinuous-v0 --steps 20000 --seeds 3 --jobs 2
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

#: a reward above this marks a rewarded transition
REWARD_THRESHOLDS = {"MountainCarContinuous-v0": 50.0, "SparsePendulum-v0": 0.5}


def variant_kwargs(variant: str) -> dict:
    if variant == "learned":
        return {}
    if variant == "ensemble":
        return {"dynamics_model": "ensemble"}
    if variant.startswith("bonus-"):
        return {"dynamics_model": "ensemble", "policy_kwargs": {"exploration_bonus": float(variant[len("bonus-") :])}}
    if variant.startswith("rnd-"):
        return {"intrinsic_reward": float(variant[len("rnd-") :])}
    raise ValueError(f"unknown variant {variant!r}: learned, ensemble, bonus-<beta> or rnd-<beta>")


def run(config: dict) -> dict:
    import gymnasium as gym
    import numpy as np
    import sparse_envs  # noqa: F401
    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_pip import PIP

    th.set_num_threads(1)
    threshold = REWARD_THRESHOLDS.get(config["env"], 0.5)

    class FirstReward(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.episode, self.first_episode, self.first_step, self.rewarded = 0, None, None, set()

        def _on_step(self) -> bool:
            if np.any(self.locals["rewards"] > threshold):
                self.rewarded.add(self.episode)
                if self.first_episode is None:
                    self.first_episode, self.first_step = self.episode, self.num_timesteps
            self.episode += int(np.sum(self.locals["dones"]))
            return True

    env = gym.make(config["env"])
    model = PIP("MlpPolicy", env, seed=config["seed"], **variant_kwargs(config["variant"]))
    callback = FirstReward()
    start = time.perf_counter()
    model.learn(config["steps"], callback=callback)
    seconds = time.perf_counter() - start
    eval_env = gym.make(config["env"])
    eval_env.reset(seed=10_000 + config["seed"])
    returns, _ = evaluate_policy(model, eval_env, n_eval_episodes=config["eval_episodes"], return_episode_rewards=True)
    record = {
        **{key: value for key, value in config.items() if key != "file"},  # where it is written is not a setting
        "first_reward_episode": callback.first_episode,
        "first_reward_step": callback.first_step,
        "rewarded_episodes": len(callback.rewarded),
        "episodes": callback.episode,
        "eval_returns": [float(r) for r in returns],
        "eval_return_mean": float(np.mean(returns)),
        "train_s": round(seconds, 1),
    }
    Path(config["file"]).write_text(json.dumps(record, indent=1))
    return record


def summarise(records: list[dict]) -> list[dict]:
    import numpy as np

    groups: dict[tuple[str, str], list[dict]] = {}
    for record in records:
        groups.setdefault((record["variant"], record["env"]), []).append(record)
    rows = []
    for (variant, env), group in sorted(groups.items()):
        group.sort(key=lambda r: r["seed"])
        firsts = [r["first_reward_episode"] for r in group]
        rows.append(
            {
                "variant": variant,
                "env": env,
                "seeds": len(group),
                "first_reward_episode": firsts,
                "found": sum(f is not None for f in firsts),
                "rewarded_episodes": [r["rewarded_episodes"] for r in group],
                "eval_return_mean": [round(r["eval_return_mean"], 1) for r in group],
                "eval_return_mean_over_seeds": round(float(np.mean([r["eval_return_mean"] for r in group])), 1),
                "train_s": [r["train_s"] for r in group],
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["MountainCarContinuous-v0"])
    parser.add_argument("--variants", nargs="+", default=["learned", "ensemble", "bonus-1"])
    parser.add_argument("--steps", type=int, default=20_000, help="training steps per run")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--eval-episodes", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=1, help="runs at a time (processes)")
    parser.add_argument("--out", default="benchmarks/results/exploration")
    parser.add_argument("--force", action="store_true", help="rerun runs whose file exists")
    args = parser.parse_args()
    for variant in args.variants:
        variant_kwargs(variant)  # unknown names fail before anything trains
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    configs, records = [], []
    for env in args.envs:
        for variant in args.variants:
            for seed in range(args.seeds):
                file = out / f"{variant}__{env}__seed{seed}.json"
                config = dict(variant=variant, env=env, seed=seed, steps=args.steps, eval_episodes=args.eval_episodes)
                if file.exists() and not args.force:
                    record = json.loads(file.read_text())
                    if {k: record.get(k) for k in config} == config:
                        records.append(record)
                        continue
                configs.append({**config, "file": str(file)})
    if args.jobs > 1 and len(configs) > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            for record in pool.map(run, configs):
                print(json.dumps({k: record[k] for k in ("variant", "env", "seed", "first_reward_episode")}), flush=True)
                records.append(record)
    else:
        for config in configs:
            records.append(run(config))
    summary = summarise(records)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
