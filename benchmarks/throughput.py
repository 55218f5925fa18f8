"""Training throughput: seconds per 1,000 steps of the whole ``learn()`` loop, PIP beside SB3's SAC, TD3 and CrossQ.

Part 1, throughput: for each task and algorithm, one model built from the project's rl-zoo configuration files
(``zoo_configs/<algo>.yml``, the section of the task where there is one, else the algorithm's defaults) learns
``--steps`` environment steps in this process, one after the other, on one torch thread. Each record has the
seconds per 1,000 steps over the whole call (random warm-up steps included), and for PIP the split that
``model.phase_clock`` keeps (planning, critic, reward model, dynamics; the rest is environment steps, the replay
buffer and SB3's bookkeeping), and the same rate over the steps after the random warm-up and the first model fit
(``trained_*``). ``ratios`` divides PIP's steps/s by each baseline's on the same task, over the whole call and over
the trained steps.

Part 4 (``--parts rollout``): decisions per second of the planner with the learned models' fused rollout against
one ``forward`` call per plan step, alternated in one process.

Part 3 (``--parts paper_grid``, about 15 minutes): the paper-scale grid-world run, PIP with Table I's settings
(``zoo_configs/pip_paper.yml``) for 20,000 episodes over ``--grid-envs`` environments that the planner plans for in
one batch, timed, then evaluated on 100 episodes.

Part 2, the thread trap: ``PIP(task)`` as written (its default ``torch_threads=1``) against the same model with
``torch_threads=None`` (torch's default threads, the behaviour before ``torch_threads`` existed) and against a user
who set one thread globally, each training ``--trap-steps`` steps and answering 500 ``predict`` calls, first alone
and then beside a busy process (a Python loop on one core).

    python benchmarks/throughput.py                      # both parts, the tasks and algorithms below
    python benchmarks/throughput.py --parts trap         # the thread trap only
    python benchmarks/throughput.py --tasks Pendulum-v1 --algos pip sac --steps 2000

The JSON is printed and written to ``--out``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

TASKS = ("SparsePendulum-v0", "ContinuousGridWorld-v0", "Pendulum-v1")
ALGOS = ("pip", "sac", "td3", "crossq")
CONFIGS = Path(__file__).resolve().parent.parent / "zoo_configs"


def section_or_defaults(algo: str, task: str, pip_conf: str | None = None) -> str | None:
    """The project's configuration file of ``algo`` (for PIP ``pip_conf`` where given) when it has a section for
    ``task``, else ``None`` (defaults)."""
    from sb3_pip.experiments.hyperparams import has_section

    path = Path(pip_conf) if algo == "pip" and pip_conf is not None else CONFIGS / f"{algo}.yml"
    return str(path) if path.exists() and has_section(path, task) else None


def build(algo: str, task: str, seed: int = 0, pip_conf: str | None = None, **hyperparams: Any) -> Any:
    """The model of ``algo`` on ``task`` with the project's settings (``hyperparams`` replace them; ``pip_conf``: PIP's
    configuration file, default ``zoo_configs/pip.yml``)."""
    import gymnasium as gym
    import sparse_envs  # noqa: F401  (registers the project's ids)

    from sb3_pip.experiments.specs import AlgoConfig
    from sb3_pip.experiments.training import build_model

    config = AlgoConfig(algo, section_or_defaults(algo, task, pip_conf), hyperparams)
    return build_model(config, task, gym.make(task), seed)


def config_name(path: str | None) -> str:
    """How a run's record names its settings: ``zoo_configs`` for the bundled files, the file for another, or
    ``defaults``."""
    if path is None:
        return "defaults"
    return "zoo_configs" if Path(path).resolve().parent == CONFIGS else Path(path).as_posix()


class WarmUpEnd(BaseCallback):
    """Notes the wall clock at the end of the first step past ``learning_starts`` (the first fit of a learned
    dynamics model included), so the rate of the steps after the warm-up can be told apart."""

    def __init__(self) -> None:
        super().__init__()
        self.at: tuple[int, float] | None = None

    def _on_step(self) -> bool:
        if self.at is None and self.num_timesteps > self.model.learning_starts:
            self.at = (self.num_timesteps, time.perf_counter())
        return True


def throughput(algo: str, task: str, steps: int, pip_conf: str | None = None) -> dict[str, Any]:
    """Train ``algo`` on ``task`` for ``steps`` steps and time the whole ``learn()`` call, and its part after the
    random warm-up (``learning_starts``) and the first model fit."""
    model = build(algo, task, pip_conf=pip_conf)
    warm_up = WarmUpEnd()
    start = time.perf_counter()
    model.learn(steps, callback=warm_up)
    end = time.perf_counter()
    seconds = end - start
    if warm_up.at is None or warm_up.at[0] >= steps:
        raise ValueError(f"--steps {steps} does not go past {algo}'s learning_starts={model.learning_starts} on {task}")
    trained_steps, trained_s = steps - warm_up.at[0], end - warm_up.at[1]
    record: dict[str, Any] = {
        "task": task,
        "algo": algo,
        "config": config_name(section_or_defaults(algo, task, pip_conf)),
        "steps": steps,
        "learning_starts": int(model.learning_starts),
        "seconds": round(seconds, 2),
        "s_per_1000_steps": round(1000.0 * seconds / steps, 2),
        "steps_per_s": round(steps / seconds, 1),
        "trained_s_per_1000_steps": round(1000.0 * trained_s / trained_steps, 2),
        "trained_steps_per_s": round(trained_steps / trained_s, 1),
    }
    clock = getattr(model, "phase_clock", None)
    if clock is not None:
        record["phases_s"] = {name: round(value, 2) for name, value in sorted(clock.seconds.items())}
        record["phases_s"]["rest"] = round(seconds - sum(clock.seconds.values()), 2)
    return record


#: a loop on one core that ends when the process that started it (whose pid it is given) does, even by ``kill -9``
BUSY_LOOP = "import os, sys\nparent = int(sys.argv[1])\nwhile os.getppid() == parent:\n    pass"


def start_busy_process() -> subprocess.Popen:
    """A busy process beside the timed runs (:data:`BUSY_LOOP`): killed when they are done, and gone by itself if this
    process is killed before it can kill it."""
    return subprocess.Popen([sys.executable, "-c", BUSY_LOOP, str(os.getpid())])


def trap_case(case: str, task: str, steps: int, default_threads: int) -> dict[str, Any]:
    """One case of the thread trap: training and ``predict`` seconds."""
    import numpy as np
    import torch as th

    th.set_num_threads(1 if case == "global_one_thread" else default_threads)
    model = build("pip", task, torch_threads=None if case == "torch_default_threads" else 1)
    start = time.perf_counter()
    model.learn(steps)
    train_s = time.perf_counter() - start
    obs = np.stack([model.observation_space.sample() for _ in range(8)])
    start = time.perf_counter()
    for index in range(500):
        model.predict(obs[index % 8], deterministic=True)
    predict_s = time.perf_counter() - start
    threads_after = th.get_num_threads()
    th.set_num_threads(default_threads)
    return {
        "case": case,
        "train_s": round(train_s, 2),
        "steps_per_s": round(steps / train_s, 1),
        "predict_ms": round(2.0 * predict_s, 3),
        "torch_threads_after": threads_after,
    }


def thread_trap(task: str, steps: int, rounds: int = 2) -> list[dict[str, Any]]:
    """The three cases, alone and beside a busy process, after an untimed warm-up run, each timed ``rounds`` times
    in turn (its mean kept), with each one's ratio to the global-one-thread case."""
    import torch as th

    default_threads = th.get_num_threads()
    cases = ("pip_as_written", "torch_default_threads", "global_one_thread")
    trap_case(cases[-1], task, min(steps, 200), default_threads)  # imports and first calls, untimed
    records = []
    for beside in ("nothing", "busy_process"):
        busy = start_busy_process() if beside == "busy_process" else None
        try:
            timed = [[trap_case(case, task, steps, default_threads) for case in cases] for _ in range(rounds)]
        finally:
            if busy is not None:
                busy.kill()
                busy.wait()
        results = []
        for index, case in enumerate(cases):
            runs = [round_[index] for round_ in timed]
            train_s, predict_ms = sum(r["train_s"] for r in runs) / rounds, sum(r["predict_ms"] for r in runs) / rounds
            results.append(
                {
                    **runs[-1],
                    "case": case,
                    "rounds": rounds,
                    "train_s": round(train_s, 2),
                    "steps_per_s": round(steps / train_s, 1),
                    "predict_ms": round(predict_ms, 3),
                    "train_s_each": [r["train_s"] for r in runs],
                }
            )
        reference = results[-1]
        for result in results:
            result.update(
                beside=beside,
                task=task,
                default_threads=default_threads,
                train_ratio_to_one_thread=round(result["steps_per_s"] / reference["steps_per_s"], 2),
                predict_ratio_to_one_thread=round(reference["predict_ms"] / result["predict_ms"], 2),
            )
            records.append(result)
    return records


def paper_grid(n_envs: int, episodes: int, eval_episodes: int) -> dict[str, Any]:
    """The paper-scale grid-world run: PIP with Table I's settings (``zoo_configs/pip_paper.yml``) for ``episodes``
    training episodes over ``n_envs`` environments planned as one batch, timed, then evaluated."""
    import sparse_envs  # noqa: F401  (registers the project's ids)
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_pip.experiments.evaluation import EpisodeEvalCallback, make_eval_env
    from sb3_pip.experiments.specs import AlgoConfig
    from sb3_pip.experiments.training import build_model

    task = "ContinuousGridWorld-v0"
    env = make_vec_env(task, n_envs=n_envs, seed=0)
    model = build_model(AlgoConfig("pip", str(CONFIGS / "pip_paper.yml")), task, env, seed=0)
    callback = EpisodeEvalCallback(make_eval_env(task, 0), episodes, episodes, eval_episodes)
    start = time.perf_counter()
    model.learn(10 * episodes * 15, callback=callback)  # the callback stops it after the episodes
    seconds = time.perf_counter() - start
    final = callback.evals[-1] if callback.evals else {}
    return {
        "task": task,
        "config": "zoo_configs/pip_paper.yml (Table I)",
        "n_envs": n_envs,
        "episodes": callback.episodes,
        "steps": int(model.num_timesteps),
        "minutes": round(seconds / 60.0, 1),
        "minutes_without_final_eval": round((seconds - final.get("eval_s", 0.0)) / 60.0, 1),
        "steps_per_s": round(model.num_timesteps / seconds, 1),
        "phases_s": {name: round(value, 1) for name, value in sorted(model.phase_clock.seconds.items())},
        "final_eval_success_rate": final.get("success_rate"),
        "final_eval_mean_return": final.get("mean_return"),
        "eval_episodes": eval_episodes,
    }


@contextlib.contextmanager
def step_by_step_rollouts(policy: Any) -> Iterator[None]:
    """
    Within the block, the planner of ``policy`` unrolls its dynamics model with one ``forward`` call per plan step:
    each of the policy's modules with a fused ``rollout`` gets ``rollout = None`` as an attribute of its own, which
    hides the method from ``sb3_pip.common.dynamics.unroll`` (it then calls ``step_by_step``). Only this policy's
    modules change, and only within the block.
    """
    fused = [module for module in policy.modules() if callable(getattr(module, "rollout", None))]
    if not fused:
        raise ValueError(f"{type(policy).__name__} has no dynamics model with a fused rollout to compare")
    for module in fused:
        module.rollout = None
    try:
        yield
    finally:
        for module in fused:
            del module.rollout


def rollout_speed(repeats: int = 3, decisions: int = 20) -> list[dict[str, Any]]:
    """Decisions per second of PIP's planner with the learned models' fused rollout against the step-by-step loop
    (one ``forward`` per step), alternated in one process: SparsePendulum-v0 with one env (pip.yml) and the grid world
    with 64 envs (Table I)."""
    import numpy as np
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_pip.experiments.specs import AlgoConfig
    from sb3_pip.experiments.training import build_model

    records = []
    for task, n_envs, conf in (("SparsePendulum-v0", 1, "pip"), ("ContinuousGridWorld-v0", 64, "pip_paper")):
        env = make_vec_env(task, n_envs=n_envs, seed=0)
        model = build_model(
            AlgoConfig("pip", str(CONFIGS / f"{conf}.yml"), {"dynamics_kwargs": {"epochs": 2}}), task, env, seed=0
        )
        model.learn(model.learning_starts + 20 * n_envs)
        obs = model.env.reset()
        seconds: dict[str, list[float]] = {"fused": [], "step_by_step": []}
        for _ in range(repeats):
            for name in seconds:
                with step_by_step_rollouts(model.policy) if name == "step_by_step" else contextlib.nullcontext():
                    start = time.perf_counter()
                    for _ in range(decisions):
                        actions, _ = model.predict(obs)
                        obs, *_ = model.env.step(actions)
                    seconds[name].append(time.perf_counter() - start)
        rate = {name: n_envs * decisions * repeats / sum(values) for name, values in seconds.items()}
        records.append(
            {
                "task": task,
                "config": f"zoo_configs/{conf}.yml",
                "n_envs": n_envs,
                "decisions_per_s_fused": round(rate["fused"], 1),
                "decisions_per_s_step_by_step": round(rate["step_by_step"], 1),
                "speedup": round(rate["fused"] / rate["step_by_step"], 2),
                "spread_s": {name: [round(float(x), 2) for x in np.array(v)] for name, v in seconds.items()},
            }
        )
    return records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parts = ["throughput", "trap", "paper_grid", "rollout"]
    parser.add_argument("--parts", nargs="+", default=parts[:2], choices=parts, help="what to run (default: throughput trap)")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--algos", nargs="+", default=list(ALGOS))
    parser.add_argument("--steps", type=int, default=3000, help="steps per throughput run (default 3000)")
    parser.add_argument(
        "--pip-conf",
        default=None,
        help="PIP's configuration file for the tasks it has a section for (default: zoo_configs/pip.yml)",
    )
    parser.add_argument("--trap-task", default="SparsePendulum-v0")
    parser.add_argument("--trap-steps", type=int, default=1500, help="steps per thread-trap run (default 1500)")
    parser.add_argument("--grid-envs", type=int, default=64, help="environments of the paper-scale grid run (default 64)")
    parser.add_argument("--grid-episodes", type=int, default=20_000, help="its training episodes (default 20,000)")
    parser.add_argument("--out", default="docs/data/throughput/throughput.json")
    args = parser.parse_args()

    import torch as th

    from sb3_pip.common.threads import torch_threads

    out = Path(args.out)
    # the parts run before (another command) are kept: each part can be rerun alone
    result: dict[str, Any] = json.loads(out.read_text(encoding="utf-8")) if out.exists() else {}
    commands = {
        **result.get("commands", {}),
        **{part: " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]]) for part in args.parts},
    }
    result.pop("command", None)
    result.update(
        {
            "machine": {
                "platform": platform.platform(),
                "cpu_count": os.cpu_count(),
                "torch": th.__version__,
                "torch_default_threads": th.get_num_threads(),
            },
            "commands": commands,
        }
    )
    out.parent.mkdir(parents=True, exist_ok=True)

    def write() -> None:  # after each part and each run, so that a long run can be followed and its start kept
        out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")

    if "trap" in args.parts:
        result["thread_trap"] = thread_trap(args.trap_task, args.trap_steps)
        write()
    if "throughput" in args.parts:
        records = result["throughput"] = []
        with torch_threads(1):  # the baselines too: their small networks are fastest on one thread here as well
            for task in args.tasks:
                for algo in args.algos:
                    records.append(throughput(algo, task, args.steps, args.pip_conf))
                    write()
        for key in ("steps_per_s", "trained_steps_per_s"):
            speed = {(r["task"], r["algo"]): r[key] for r in records}
            result[f"ratios_{key}"] = {
                f"{task} pip/{algo}": round(speed[task, "pip"] / speed[task, algo], 2)
                for task in args.tasks
                for algo in args.algos
                if algo != "pip" and (task, "pip") in speed and (task, algo) in speed
            }
    if "rollout" in args.parts:
        th.set_num_threads(1)
        result["rollout"] = rollout_speed()
    if "paper_grid" in args.parts:
        th.set_num_threads(1)
        result["paper_grid"] = paper_grid(args.grid_envs, args.grid_episodes, eval_episodes=100)
    write()
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
