"""Sample-efficiency benchmark: PIP against SAC, TD3 and CACLA, side by side, on the sparse-reward environments.

For each (algorithm, environment, seed) the agent trains for ``--episodes`` episodes; every ``--eval-every`` training
episodes a noise-free evaluation (``deterministic=True``) of ``--eval-episodes`` episodes records the success rate
(``info["is_success"]`` at the episode's last step) and the mean return. SparsePendulum-v0 is evaluated on the swing-up
(``reset_mode="lower_half"``: a start in the lower half at zero velocity), ContinuousGridWorld-v0 from uniform starts.
The evaluation episodes start from the same states at every evaluation point (seeded resets).

Algorithms (``--algos``):

* ``pip-learned``  PIP with the settings sb3-pip ships, ``zoo_configs/pip.yml`` (chosen by this benchmark; see
  docs/results.md): a learned dynamics model fitted on the first ``learning_starts`` random steps.
* ``pip-perfect``  the same with the perfect (true) dynamics model and ``learning_starts=0`` (no world model to fit).
* ``pip-paper``    PIP with the paper's settings, ``zoo_configs/pip_paper.yml`` (Table I of Wulur et al., 2021), learned
  model.
* ``sac``          Stable-Baselines3's SAC with its defaults (plain MLP 256-256) and gamma 0.95 (SPEC section 6).
* ``td3``          Stable-Baselines3's TD3 with its defaults, gamma 0.95 and Gaussian exploration noise of standard
  deviation 0.5 in SB3's scaled action units [-1, 1] (SPEC section 6).
* ``sac-zoo``, ``td3-zoo``, ``cacla-zoo``  the bundled rl-zoo configurations (``zoo_configs/<algo>.yml``, resolved by
  :func:`sb3_pip.zoo.config_path`; ``policy_kwargs`` strings are evaluated in rl-zoo's own namespace after
  :func:`sb3_pip.zoo.register`, as ``sb3-pip train`` does). td3-zoo and cacla-zoo are the paper's Table I baselines;
  sac.yml is SB3's defaults with gamma 0.95, i.e. the same as ``sac``.

``--pip-net-arch`` replaces the critic's hidden layers of the PIP variants (e.g. ``--pip-net-arch 64 64 32``) and
``--pip-kwargs '{"gradient_steps": 1}'`` (JSON) overrides any other PIP argument of pip-learned and pip-perfect.

Per (algorithm, environment) the summary gives the first episode count at which the evaluation success rate reaches
``--threshold`` (90%; mean, min and max over the seeds that reached it, and how many did), the final success rate and
return, the mean training return over the last 10% of episodes, and the first episode at which the mean training
return over the last ``--return-window`` episodes (50) reaches ``--return-target`` (ContinuousGridWorld-v0: 12, the
target of SPEC section 6; the optimum is about 13).

Resumable: each run writes ``<algo>__<env>__seed<k>.json`` into ``--out`` when it finishes; a run whose file exists with
the same settings is not rerun (``--force`` reruns it). The settings compared are the command-line ones: after
editing a bundled configuration (``zoo_configs/*.yml``), pass ``--force`` or delete the affected files.
``summary.json`` (also printed on stdout) and the figure
``sample_efficiency.png`` (evaluation success rate and the moving average of the training return vs. training
episodes, one column per environment, mean over seeds with a min-max band) and ``summary.md`` (the summary as a
Markdown table) are written from the per-run files. Each process uses one torch thread.

    # quick look (minutes)
    python benchmarks/sample_efficiency.py --algos pip-perfect sac --envs ContinuousGridWorld-v0 --episodes 50 --seeds 1
    # the targets of SPEC section 6 (about 2 h on 2 cores; the command behind docs/results.md)
    python benchmarks/sample_efficiency.py --episodes 400 --episodes-per-env SparsePendulum-v0=250 \
        --exclude td3-zoo@SparsePendulum-v0 --seeds 3 --jobs 2 --eval-episodes 10
    # an ablation: PIP with the paper's one critic update per episode
    python benchmarks/sample_efficiency.py --algos pip-perfect --pip-kwargs '{"gradient_steps": 1}' --out /tmp/gs1
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

ENVS = ("SparsePendulum-v0", "ContinuousGridWorld-v0")
ALGOS = ("pip-learned", "pip-perfect", "pip-paper", "sac", "td3", "sac-zoo", "td3-zoo", "cacla-zoo")
# the default selection: sac-zoo is the same as sac, and pip-paper (1024-512-256 critic) is slow on the pendulum
DEFAULT_ALGOS = ("pip-learned", "pip-perfect", "sac", "td3", "td3-zoo", "cacla-zoo")
# mean training return (over --return-window episodes) to reach, per environment (SPEC section 6)
RETURN_TARGETS = {"ContinuousGridWorld-v0": 12.0}
DEFAULT_OUT = "benchmarks/results/sample_efficiency"
# settings a finished run's file must match to be reused
RUN_KEYS = ("algo", "env", "seed", "episodes", "eval_every", "eval_episodes", "pip_net_arch", "pip_kwargs", "device")


def zoo_hyperparams(algo: str, env_id: str, env: Any) -> dict[str, Any]:
    """
    The keyword arguments of the bundled rl-zoo configuration of ``algo`` on ``env_id``, preprocessed as rl-zoo does:
    schedules, ``train_freq`` lists, ``policy_kwargs`` strings (evaluated in ``rl_zoo3.exp_manager``'s namespace, into
    which :func:`sb3_pip.zoo.register` has put RBFFeaturesExtractor & co.) and ``noise_type``/``noise_std``.
    """
    import rl_zoo3.exp_manager
    import yaml
    from rl_zoo3.exp_manager import ExperimentManager

    from sb3_pip.zoo import config_path, register

    register()
    with open(config_path(algo), encoding="utf-8") as file:
        hyperparams = dict(yaml.safe_load(file)[env_id])
    hyperparams.pop("n_timesteps", None)
    hyperparams.pop("policy", None)
    hyperparams = ExperimentManager._preprocess_schedules(hyperparams)
    if isinstance(hyperparams.get("train_freq"), list):
        hyperparams["train_freq"] = tuple(hyperparams["train_freq"])
    for key in ("policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs"):
        if isinstance(hyperparams.get(key), str):
            hyperparams[key] = eval(hyperparams[key], vars(rl_zoo3.exp_manager))
    # rl-zoo's noise parsing (it prints a line: keep stdout for the JSON)
    with contextlib.redirect_stdout(sys.stderr):
        hyperparams = ExperimentManager._preprocess_action_noise(SimpleNamespace(), hyperparams, {}, env)  # type: ignore[arg-type]
    return hyperparams


def make_model(config: dict[str, Any], env: Any) -> Any:
    """The algorithm of ``config["algo"]`` on ``env``, seeded with ``config["seed"]``."""
    from stable_baselines3 import SAC, TD3
    from stable_baselines3.common.noise import NormalActionNoise

    from sb3_pip import CACLA, PIP

    algo, env_id = config["algo"], config["env"]
    common = dict(seed=config["seed"], device=config["device"], verbose=0)
    if algo == "sac":
        return SAC("MlpPolicy", env, gamma=0.95, **common)
    if algo == "td3":
        n_actions = env.action_space.shape[0]
        noise = NormalActionNoise(mean=np.zeros(n_actions), sigma=0.5 * np.ones(n_actions))
        return TD3("MlpPolicy", env, gamma=0.95, action_noise=noise, **common)
    zoo_algo = {"pip-learned": "pip", "pip-perfect": "pip", "pip-paper": "pip_paper"}.get(algo, algo.replace("-zoo", ""))
    hyperparams = zoo_hyperparams(zoo_algo, env_id, env)
    if algo == "pip-perfect":
        hyperparams.update(dynamics_model="perfect", learning_starts=0)  # no world model to fit
    if algo in ("pip-learned", "pip-perfect"):
        hyperparams.update(config.get("pip_kwargs") or {})
    if algo.startswith("pip") and config.get("pip_net_arch"):
        hyperparams["policy_kwargs"] = {**hyperparams.get("policy_kwargs", {}), "net_arch": list(config["pip_net_arch"])}
    cls = {"pip": PIP, "pip_paper": PIP, "sac": SAC, "td3": TD3, "cacla": CACLA}[zoo_algo]
    return cls("MlpPolicy", env, **hyperparams, **common)


def make_eval_env(env_id: str) -> Any:
    import gymnasium as gym

    import sb3_pip  # noqa: F401  (registers the environments)

    if env_id == "SparsePendulum-v0":
        return gym.make(env_id, reset_mode="lower_half")  # the swing-up: lower half, zero velocity
    return gym.make(env_id)


def evaluate(model: Any, env: Any, n_episodes: int, seed: int) -> tuple[float, float]:
    """Noise-free episodes (seeded starts): success rate (``is_success`` at the last step) and mean return."""
    successes, returns = [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=100_000 + 1000 * seed + episode)
        episode_start, done, total, info = True, False, 0.0, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True, episode_start=np.array([episode_start]))
            episode_start = False
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            done = terminated or truncated
        successes.append(bool(info.get("is_success", False)))
        returns.append(total)
    return float(np.mean(successes)), float(np.mean(returns))


def make_callback(config: dict[str, Any], eval_env: Any) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeEvalCallback(BaseCallback):
        """
        Count training episodes, evaluate every ``eval_every`` of them and stop after ``episodes``. The evaluation of
        an episode count runs at the start of the next rollout, i.e. after the updates that followed that episode.
        """

        def __init__(self) -> None:
            super().__init__()
            self.episodes = 0
            self.pending = False
            self.finished = False
            self.evals: list[dict[str, float]] = []

        def _evaluate(self) -> None:
            self.pending = False
            start = time.perf_counter()
            success, mean_return = evaluate(self.model, eval_env, config["eval_episodes"], config["seed"])
            self.evals.append(
                dict(
                    episode=self.episodes,
                    timesteps=int(self.num_timesteps),
                    success_rate=success,
                    mean_return=mean_return,
                    eval_s=round(time.perf_counter() - start, 2),
                )
            )

        def _on_step(self) -> bool:
            if self.finished:
                return False
            done = int(np.sum(self.locals["dones"]))
            if done:
                self.episodes += done
                if self.episodes % config["eval_every"] == 0 or self.episodes >= config["episodes"]:
                    self.pending = True
                self.finished = self.episodes >= config["episodes"]
            return True

        def _on_rollout_start(self) -> None:
            if self.pending:
                self._evaluate()

        def _on_training_end(self) -> None:
            if self.pending:
                self._evaluate()

    return EpisodeEvalCallback()


def run_file(out: str, algo: str, env_id: str, seed: int) -> Path:
    return Path(out) / f"{algo}__{env_id}__seed{seed}.json"


def write_json(path: Path, data: Any) -> None:
    """Write through a temporary file renamed over ``path`` (a killed run leaves no half-written file)."""
    tmp = path.with_name(f"{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def run(config: dict[str, Any]) -> dict[str, Any]:
    """Train and evaluate one (algo, env, seed); write its JSON file; return the record."""
    import gymnasium as gym
    import torch as th
    from stable_baselines3.common.monitor import Monitor

    import sb3_pip  # noqa: F401  (registers the environments)

    th.set_num_threads(1)
    env = Monitor(gym.make(config["env"]))
    eval_env = make_eval_env(config["env"])
    model = make_model(config, env)
    callback = make_callback(config, eval_env)
    max_steps = env.spec.max_episode_steps if env.spec is not None else 1000
    start = time.perf_counter()
    model.learn((config["episodes"] + 2) * max_steps, callback=callback)
    train_s = time.perf_counter() - start
    returns = [round(float(r), 4) for r in env.get_episode_rewards()][: config["episodes"]]
    tail = returns[-max(1, len(returns) // 10) :]
    record = {
        **config,
        "episodes_done": callback.episodes,
        "timesteps": int(model.num_timesteps),
        "evals": callback.evals,
        "train_returns": returns,
        "train_return_last10pct": float(np.mean(tail)) if tail else None,
        "wall_clock_s": round(train_s, 1),
        "eval_wall_clock_s": round(sum(e["eval_s"] for e in callback.evals), 1),
    }
    write_json(run_file(config["out"], config["algo"], config["env"], config["seed"]), record)
    return record


def load_run(path: Path, config: dict[str, Any]) -> dict[str, Any] | None:
    """The finished run in ``path`` if it has the settings of ``config``, else ``None``."""
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    if any(record.get(key) != config.get(key) for key in RUN_KEYS):
        print(f"{path} has other settings: rerunning it", file=sys.stderr)
        return None
    return record


def first_reaching(evals: list[dict[str, float]], threshold: float) -> int | None:
    for point in evals:
        if point["success_rate"] >= threshold:
            return int(point["episode"])
    return None


def window_means(returns: list[float], window: int) -> np.ndarray:
    """Means of every ``window`` consecutive training returns: element ``i`` covers episodes ``i + 1 .. i + window``."""
    return np.convolve(np.asarray(returns, dtype=np.float64), np.ones(window) / window, mode="valid")


def first_return_reaching(returns: list[float], target: float, window: int) -> int | None:
    """The first episode count ``e >= window`` whose last ``window`` training returns average at least ``target``."""
    if len(returns) < window:
        return None
    hits = np.flatnonzero(window_means(returns, window) >= target - 1e-9)
    return int(hits[0]) + window if hits.size else None


def _spread(values: list[int | None]) -> dict[str, Any]:
    """How many of the per-seed episode counts ``values`` are not ``None`` (reached), and their mean, min and max."""
    reached = [v for v in values if v is not None]
    return {
        "seeds_reaching": len(reached),
        "mean": float(np.mean(reached)) if reached else None,
        "min": min(reached) if reached else None,
        "max": max(reached) if reached else None,
    }


def summarize(
    records: list[dict[str, Any]], algos: list[str], envs: list[str], threshold: float, window: int = 50
) -> list[dict[str, Any]]:
    summary = []
    for env_id in envs:
        for algo in algos:
            rows = [r for r in records if r["algo"] == algo and r["env"] == env_id]
            if not rows:
                continue
            firsts = [first_reaching(r["evals"], threshold) for r in rows]
            spread = _spread(firsts)
            finals = [r["evals"][-1] for r in rows if r["evals"]]
            summary.append(
                {
                    "algo": algo,
                    "env": env_id,
                    "seeds": len(rows),
                    "threshold": threshold,
                    "episodes_to_threshold": firsts,
                    "seeds_reaching_threshold": spread["seeds_reaching"],
                    "episodes_to_threshold_mean": spread["mean"],
                    "episodes_to_threshold_min": spread["min"],
                    "episodes_to_threshold_max": spread["max"],
                    "final_success_rate_mean": float(np.mean([f["success_rate"] for f in finals])) if finals else None,
                    "final_return_mean": float(np.mean([f["mean_return"] for f in finals])) if finals else None,
                    "train_return_last10pct_mean": float(np.mean([r["train_return_last10pct"] for r in rows])),
                    "wall_clock_s_mean": float(np.mean([r["wall_clock_s"] for r in rows])),
                }
            )
            if env_id in RETURN_TARGETS:
                target = RETURN_TARGETS[env_id]
                firsts = [first_return_reaching(r["train_returns"], target, window) for r in rows]
                spread = _spread(firsts)
                summary[-1].update(
                    return_target=target,
                    return_window=window,
                    episodes_to_return_target=firsts,
                    seeds_reaching_return_target=spread["seeds_reaching"],
                    episodes_to_return_target_mean=spread["mean"],
                    episodes_to_return_target_min=spread["min"],
                    episodes_to_return_target_max=spread["max"],
                )
    return summary


def plot(
    records: list[dict[str, Any]], algos: list[str], envs: list[str], threshold: float, path: Path, window: int = 50
) -> None:
    """
    Top row: evaluation success rate vs. training episodes; bottom row: training return averaged over the last
    ``window`` episodes. One column per environment, mean over seeds with a min-max band.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def band(ax: Any, x: np.ndarray, y: np.ndarray, label: str, **line_kwargs: Any) -> None:
        """The mean over seeds (rows of ``y``) with a band from the lowest to the highest seed."""
        (line,) = ax.plot(x, y.mean(axis=0), label=label, **line_kwargs)
        ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=line.get_color(), alpha=0.2)

    fig, axes = plt.subplots(2, len(envs), figsize=(6 * len(envs), 8), squeeze=False)
    for ax, env_id in zip(axes[1], envs, strict=True):
        for algo in algos:
            rows = [r for r in records if r["algo"] == algo and r["env"] == env_id and len(r["train_returns"]) >= window]
            if not rows:
                continue
            n = min(len(r["train_returns"]) for r in rows)
            y = np.array([window_means(r["train_returns"][:n], window) for r in rows])
            band(ax, np.arange(window, n + 1), y, f"{algo} ({len(rows)} seeds)")
        if env_id in RETURN_TARGETS:
            ax.axhline(RETURN_TARGETS[env_id], color="grey", linestyle="--", linewidth=0.8)
        ax.set_xlabel("training episodes")
        ax.set_ylabel(f"training return (mean of the last {window} episodes)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    for ax, env_id in zip(axes[0], envs, strict=True):
        for algo in algos:
            rows = [r for r in records if r["algo"] == algo and r["env"] == env_id and r["evals"]]
            if not rows:
                continue
            n_points = min(len(r["evals"]) for r in rows)
            x = np.array([p["episode"] for p in rows[0]["evals"][:n_points]])
            y = np.array([[p["success_rate"] for p in r["evals"][:n_points]] for r in rows])
            band(ax, x, y, f"{algo} ({len(rows)} seeds)", marker=".")
        ax.axhline(threshold, color="grey", linestyle="--", linewidth=0.8)
        ax.set_title(env_id + (" (swing-up from the lower half)" if env_id == "SparsePendulum-v0" else ""))
        ax.set_xlabel("training episodes")
        ax.set_ylabel("evaluation success rate")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt(value: Any, digits: int = 1) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown_table(summary: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table (one row per algorithm and environment)."""
    lines = [
        "| env | algorithm | seeds | episodes to 90% eval success: per seed (mean) | final eval success | final eval return "
        "| train return, last 10% | episodes to train return target: per seed (mean) | wall clock per run (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in summary:
        firsts = ", ".join(_fmt(f) for f in row["episodes_to_threshold"])
        target = "-"
        if "return_target" in row:
            per_seed = ", ".join(_fmt(f) for f in row["episodes_to_return_target"])
            target = f"{per_seed} ({_fmt(row['episodes_to_return_target_mean'], 0)}) for {row['return_target']:g}"
        lines.append(
            f"| {row['env']} | {row['algo']} | {row['seeds']} | {firsts} ({_fmt(row['episodes_to_threshold_mean'], 0)}) "
            f"| {_fmt(row['final_success_rate_mean'], 2)} | {_fmt(row['final_return_mean'])} "
            f"| {_fmt(row['train_return_last10pct_mean'])} | {target} | {_fmt(row['wall_clock_s_mean'], 0)} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--algos", nargs="+", default=list(DEFAULT_ALGOS), choices=ALGOS, help=f"algorithms ({' '.join(DEFAULT_ALGOS)})"
    )
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=ENVS, help="environments (default: both)")
    parser.add_argument("--episodes", type=int, default=400, help="training episodes per run (default 400)")
    parser.add_argument(
        "--episodes-per-env",
        nargs="+",
        default=[],
        metavar="ENV=N",
        help="training episodes of one environment, overriding --episodes, e.g. SparsePendulum-v0=250",
    )
    parser.add_argument(
        "--exclude",
        nargs="+",
        default=[],
        metavar="ALGO@ENV",
        help="(algorithm, environment) pairs not to run, e.g. td3-zoo@SparsePendulum-v0",
    )
    parser.add_argument("--seeds", type=int, default=3, help="number of seeds, 0 .. N-1 (default 3)")
    parser.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    parser.add_argument("--eval-every", type=int, default=10, help="evaluate every N training episodes (default 10)")
    parser.add_argument("--eval-episodes", type=int, default=20, help="episodes per evaluation (default 20)")
    parser.add_argument("--threshold", type=float, default=0.9, help="success rate to reach (default 0.9)")
    parser.add_argument(
        "--pip-net-arch",
        type=int,
        nargs="+",
        default=None,
        metavar="UNITS",
        help="hidden layers of PIP's critic (every PIP variant), overriding the configuration's (pip.yml: 256 256 on the "
        "pendulum and 64 64 32 on the grid world; Table I: 1024 512 256 and 64 64 32)",
    )
    parser.add_argument(
        "--pip-kwargs",
        type=json.loads,
        default=None,
        metavar="JSON",
        help="a JSON object of PIP arguments overriding the shipped defaults of pip-learned and pip-perfect, "
        """e.g. '{"gradient_steps": 1}'""",
    )
    parser.add_argument(
        "--return-window", type=int, default=50, help="episodes averaged for the training-return target (default 50)"
    )
    parser.add_argument("--device", default="cpu", help="torch device of the models (default cpu)")
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"folder of the per-run files, summary and figure ({DEFAULT_OUT})")
    parser.add_argument("--force", action="store_true", help="rerun runs that have a finished file")
    args = parser.parse_args(argv)
    if args.pip_kwargs is not None and not isinstance(args.pip_kwargs, dict):
        parser.error(f"--pip-kwargs must be a JSON object such as '{{\"gradient_steps\": 1}}', got {args.pip_kwargs!r}")
    episodes = dict.fromkeys(ENVS, args.episodes)
    for item in args.episodes_per_env:
        env_id, _, count = item.partition("=")
        if env_id not in ENVS or not count.isdigit() or int(count) < 1:
            parser.error(f"--episodes-per-env takes ENV=N with ENV one of {', '.join(ENVS)} and N >= 1, got {item!r}")
        episodes[env_id] = int(count)
    for item in args.exclude:
        algo, _, env_id = item.partition("@")
        if algo not in ALGOS or env_id not in ENVS:
            parser.error(f"--exclude takes ALGO@ENV with ALGO one of {', '.join(ALGOS)} and ENV one of {', '.join(ENVS)}")
    for name in ("episodes", "seeds", "jobs", "eval_every", "eval_episodes", "return_window"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    configs = [
        dict(
            algo=algo,
            env=env_id,
            seed=seed,
            episodes=episodes[env_id],
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            pip_net_arch=args.pip_net_arch if algo.startswith("pip") else None,
            pip_kwargs=args.pip_kwargs if algo in ("pip-learned", "pip-perfect") else None,
            device=args.device,
            out=str(out),
        )
        for env_id in args.envs
        for algo in args.algos
        for seed in range(args.seeds)
        if f"{algo}@{env_id}" not in args.exclude
    ]
    records, todo, skipped = [], [], []
    for config in configs:
        record = None if args.force else load_run(run_file(args.out, config["algo"], config["env"], config["seed"]), config)
        if record is None:
            todo.append(config)
        else:
            records.append(record)
            skipped.append(run_file(args.out, config["algo"], config["env"], config["seed"]).name)
    if skipped:
        print(f"{len(skipped)} finished runs reused (--force reruns them)", file=sys.stderr)
    if todo:
        if args.jobs > 1 and len(todo) > 1:
            with ProcessPoolExecutor(max_workers=args.jobs) as pool:
                records += list(pool.map(run, todo))
        else:
            records += [run(config) for config in todo]
    order = {(c["algo"], c["env"], c["seed"]): i for i, c in enumerate(configs)}
    records.sort(key=lambda r: order[(r["algo"], r["env"], r["seed"])])

    figure = out / "sample_efficiency.png"
    plot(records, args.algos, args.envs, args.threshold, figure, args.return_window)
    result = {
        "argv": sys.argv[1:] if argv is None else list(argv),
        "settings": {k: v for k, v in vars(args).items() if k != "force"},
        "summary": summarize(records, args.algos, args.envs, args.threshold, args.return_window),
        "runs": [{k: v for k, v in r.items() if k != "train_returns"} for r in records],
        "ran": [run_file(args.out, c["algo"], c["env"], c["seed"]).name for c in todo],
        "reused": skipped,
        "figure": str(figure),
    }
    write_json(out / "summary.json", result)
    (out / "summary.md").write_text(markdown_table(result["summary"]), encoding="utf-8")
    print(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
