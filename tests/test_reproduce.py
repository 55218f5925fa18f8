"""
``sb3-pip reproduce``: its paper-specific helpers against hand-computed values, the commands it builds (parsed by
rl-zoo's own argument action), bad input, and one tiny end-to-end reproduction through the command line (grid world
20 episodes x 2 seeds, pendulum 3 episodes x 1 seed, tiny networks from ``--conf`` files) that is then reused, not
retrained. The pipeline's own units (statistics, runner, launcher) are tested in test_experiments.py.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rl_zoo3.utils import StoreDict

from sb3_pip.experiments import plan
from sb3_pip.experiments.records import write_json
from sb3_pip.experiments.specs import train_args
from sb3_pip.experiments.zoo_runs import command
from sb3_pip.reproduce import VARIANTS, Claim, plan_runs, reproduce_main, smoothing_window, verdict

GRID, PENDULUM = "ContinuousGridWorld-v0", "SparsePendulum-v0"
ENV = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}

# --- the paper's helpers, by hand -----------------------------------------------------------------------------------


def test_smoothing_window_scales_the_papers_1000_of_20000():
    assert smoothing_window(20_000) == 1000
    assert smoothing_window(1000) == 50
    assert smoothing_window(100) == 10  # at least 10
    assert smoothing_window(3) == 3  # at most the run


def _row(episodes: int, **cis: tuple[float, float]) -> dict:
    return {"episodes": episodes, "metrics": {k: {"iqm": sum(ci) / 2, "ci": ci} for k, ci in cis.items()}}


def test_verdicts_say_what_the_numbers_can_support():
    ends_above_10 = Claim("ends above 10", "final_train_return", ">", 10.0)
    assert verdict(ends_above_10, _row(20_000, final_train_return=(10.5, 12)), {}) == "holds"
    assert verdict(ends_above_10, _row(20_000, final_train_return=(7, 9)), {}) == "does not hold"
    assert verdict(ends_above_10, _row(20_000, final_train_return=(9, 11)), {}).startswith("inconclusive")
    assert verdict(ends_above_10, _row(1000, final_train_return=(11, 12)), {}).startswith("not testable at this scale")
    never = Claim("eval return 0 throughout", "max_eval_return", "<=", 0.0, throughout=True)
    assert verdict(never, _row(300, max_eval_return=(0, 0)), {}) == "holds over the 300 episodes run (the paper: 20,000)"
    assert verdict(never, _row(300, max_eval_return=(2, 5)), {}) == "does not hold"
    best = Claim("best", "final_train_return", ">", ("cacla", "td3"), needs_episodes=100)
    rows = {"cacla": _row(100, final_train_return=(1, 2)), "td3": _row(100, final_train_return=(0, 1))}
    assert verdict(best, _row(100, final_train_return=(3, 4)), rows) == "holds"
    assert verdict(best, _row(100, final_train_return=(1.5, 4)), rows) == "inconclusive (95% CIs overlap)"
    assert verdict(best, _row(100, final_train_return=(3, 4)), {"cacla": rows["cacla"]}) == "not testable: run td3 too"
    assert verdict(Claim("not in the paper"), _row(100), {}) == "-"


# --- the commands ---------------------------------------------------------------------------------------------------


def _zoo_dicts(args: list[str]) -> dict:
    """The ``-params`` and ``--eval-env-kwargs`` of ``args`` as rl-zoo's train parses them (its StoreDict action)."""
    parser = argparse.ArgumentParser()
    parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict)
    parser.add_argument("--eval-env-kwargs", nargs="+", action=StoreDict)
    known, _ = parser.parse_known_args(args)
    return {"hyperparams": known.hyperparams, "eval_env_kwargs": known.eval_env_kwargs}


def _run(variant: str, env_id: str, log_folder: Path, episodes: int = 40):
    """The reproduction's run of ``variant`` on ``env_id`` with seed 2 (seeds 0, 1, 2 planned)."""
    specs = plan_runs([variant], [env_id], 3, {env_id: episodes}, {env_id: 5}, 3, log_folder)
    return specs[-1]


def test_train_commands(tmp_path):
    monitor = {"info_keywords": ("is_success",)}
    perfect_run = _run("pip-perfect", PENDULUM, tmp_path)
    perfect = train_args(perfect_run)
    assert perfect[:4] == ["--algo", "pip", "--env", PENDULUM]
    folder = str(tmp_path / "pip-perfect" / PENDULUM / "seed2")
    expected = {"-n": "4000", "--seed": "2", "--eval-freq": "500", "--eval-episodes": "3", "-f": folder}
    assert {flag: perfect[perfect.index(flag) + 1] for flag in expected} == expected
    assert _zoo_dicts(perfect) == {
        "hyperparams": {"dynamics_model": "perfect", "learning_starts": 0, "monitor_kwargs": monitor},
        "eval_env_kwargs": {"reset_mode": "lower_half"},
    }
    assert perfect.count("-params") == 1  # rl-zoo keeps only the last -params list
    for variant in ("pip-learned", "cacla", "td3", "sac"):
        args = train_args(_run(variant, GRID, tmp_path))
        assert args[1] == VARIANTS[variant].algo and args[args.index("-n") + 1] == "600"
        assert _zoo_dicts(args) == {"hyperparams": {"monitor_kwargs": monitor}, "eval_env_kwargs": None}
        assert "-conf" not in args  # the bridge's bundled Table I configuration
    assert command(_run("td3", PENDULUM, tmp_path))[:4] == [sys.executable, "-m", "sb3_pip", "train"]


def test_a_finished_run_is_reused_only_with_its_settings(tmp_path):
    run = _run("cacla", GRID, tmp_path)
    assert plan([run]).todo == [run]
    run.folder.mkdir(parents=True)
    write_json(run.result_file, {**run.identity(), "wall_clock_s": 1.0})
    # the same run with its folder spelt otherwise (relative to the working directory)
    same = _run("cacla", GRID, Path(os.path.relpath(tmp_path)))
    assert same.folder != run.folder and [spec for spec, _ in plan([same]).reused] == [same]
    longer = _run("cacla", GRID, tmp_path, episodes=41)
    conflicts = plan([longer]).conflicts
    assert [spec for spec, _ in conflicts] == [longer] and conflicts[0][1]["episodes"] == 40
    assert plan([longer], force=True).todo == [longer]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--algos", "ppo"], "argument --algos: invalid choice: 'ppo'"),
        (["--envs", "Pendulum-v1"], "argument --envs: invalid choice"),
        (["--scale", "0"], "argument --scale: must be > 0"),
        (["--scale", "1e-6"], "--scale 1e-06 gives 0 episodes; use --scale >= 5e-05"),
        (["--jobs", "0"], "argument --jobs: must be > 0"),
        (["--seeds", "two"], "argument --seeds: must be a int"),
        (["--episodes-per-env", "Foo=3"], "--episodes-per-env: unknown environment 'Foo'"),
        (["--episodes-per-env", f"{GRID}=-1"], "must be a positive integer"),
        (["--episodes-per-env", GRID], "argument --episodes-per-env: must be ENV=N"),
        (["--episodes", "5", "--eval-every", "10"], "--eval-every 10 is more than the 5 episodes"),
        (["--conf", "ppo=x.yml"], "--conf ppo=x.yml: unknown algorithm"),
        (["--conf", "pip=missing.yml"], "--conf pip=missing.yml: no such file"),
    ],
)
def test_bad_input_names_the_option(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        reproduce_main(argv)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


# --- end to end, through the command line --------------------------------------------------------------------------

TINY_PLANNER = "planner_kwargs=dict(n_particles=8, n_iterations=1, plan_length=3, n_neighbors=4)"
TINY_CONFS = {
    "pip": f"""
{GRID}:
  n_timesteps: 300
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[16], features_extractor_kwargs=dict(n_centers=(5, 5)), {TINY_PLANNER})"
  train_freq: [1, "episode"]
  batch_size: 32
  learning_starts: 60
  dynamics_kwargs: {{epochs: 2}}
{PENDULUM}:
  n_timesteps: 300
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[16], features_extractor_kwargs=dict(n_centers=(3, 3, 5)), {TINY_PLANNER})"
  train_freq: [1, "episode"]
  batch_size: 32
  learning_starts: 100
  dynamics_kwargs: {{epochs: 2}}
""",
    "cacla": f"""
{GRID}:
  n_timesteps: 300
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[16], features_extractor_kwargs=dict(n_centers=(5, 5)))"
  batch_size: 32
  learning_starts: 30
{PENDULUM}:
  n_timesteps: 300
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[16], features_extractor_kwargs=dict(n_centers=(3, 3, 5)))"
  batch_size: 32
  learning_starts: 100
""",
}
COMMON = ["--eval-episodes", "1", "--log-folder", "logs", "--out", "results", "--conf", "pip=pip.yml", "--conf",
          "cacla=cacla.yml"]  # fmt: skip
GRID_ARGS = ["--envs", GRID, "--algos", "pip-learned", "pip-perfect", "cacla", "--seeds", "2", "--episodes", "20"]
PENDULUM_ARGS = ["--envs", PENDULUM, "--algos", "pip-perfect", "cacla", "--seeds", "1", "--episodes", "3"]


def reproduce(*args: str, cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "sb3_pip", "reproduce", *args]
    result = subprocess.run(
        command, cwd=cwd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=600
    )
    if check:
        assert result.returncode == 0, result.stdout[-6000:]
    return result


def monitor_rows(run_folder: Path, algo: str, env_id: str) -> list[dict[str, str]]:
    (monitor,) = (run_folder / algo / f"{env_id}_1").glob("*.monitor.csv")
    return list(csv.DictReader(monitor.read_text().splitlines()[1:]))


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    """Two invocations (grid world, then the pendulum into the same folders), with a killed run left behind."""
    cwd = tmp_path_factory.mktemp("reproduce")
    for algo, text in TINY_CONFS.items():
        (cwd / f"{algo}.yml").write_text(text)
    first = reproduce(*GRID_ARGS, *COMMON, cwd=cwd).stdout
    killed = cwd / "logs" / "cacla" / PENDULUM / "seed0"
    (killed / "cacla").mkdir(parents=True)
    (killed / "cacla" / "leftover.txt").write_text("from a killed run")
    second = reproduce(*PENDULUM_ARGS, *COMMON, cwd=cwd).stdout
    return cwd, first, second


@pytest.mark.slow
def test_runs_train_through_the_zoo_bridge(reproduction):
    cwd, first, second = reproduction
    assert "trained 6 runs; failed 0" in first and "trained 2 runs; failed 0" in second
    logs = cwd / "logs"
    assert not (logs / "cacla" / PENDULUM / "seed0" / "cacla" / "leftover.txt").exists()  # the killed run was restarted
    for variant, env_id, seeds, episodes in [
        ("pip-learned", GRID, 2, 20), ("pip-perfect", GRID, 2, 20), ("cacla", GRID, 2, 20),
        ("pip-perfect", PENDULUM, 1, 3), ("cacla", PENDULUM, 1, 3),
    ]:  # fmt: skip
        steps = {GRID: 15, PENDULUM: 100}[env_id]
        for seed in range(seeds):
            folder = logs / variant / env_id / f"seed{seed}"
            done = json.loads((folder / "done.json").read_text())
            assert done["episodes"] == episodes and done["wall_clock_s"] > 0
            algo = VARIANTS[variant].algo
            rows = monitor_rows(folder, algo, env_id)
            # every episode runs to the time limit, so training episodes = timesteps / max_episode_steps
            assert len(rows) == episodes and {int(row["l"]) for row in rows} == {steps}
            assert {row["is_success"] for row in rows} <= {"True", "False"}  # monitor_kwargs reached the Monitor
            # the record holds the run's curves: its training episodes and an evaluation after every episode
            assert done["train_returns"] == [float(row["r"]) for row in rows]
            assert done["train_successes"] == [row["is_success"] == "True" for row in rows]
            assert [e["episode"] for e in done["evals"]] == list(range(1, episodes + 1))
            evaluations = np.load(folder / algo / f"{env_id}_1" / "evaluations.npz")
            np.testing.assert_array_equal(evaluations["timesteps"], steps * np.arange(1, episodes + 1))  # every episode
            assert evaluations["successes"].shape == (episodes, 1)
            log = (folder / "train.log").read_text()
            assert ("eval_env_kwargs={'reset_mode': 'lower_half'}" in log) == (env_id == PENDULUM)
            if variant == "pip-perfect":
                assert "('dynamics_model', 'perfect')" in log and "('learning_starts', 0)" in log
                assert "dynamics model fitted" not in log


@pytest.mark.slow
def test_figures_and_tables(reproduction):
    cwd, _, _ = reproduction
    results = cwd / "results"
    for name in ("fig5_gridworld_training.png", "fig6_pendulum_training.png", "fig7_pendulum_evaluation.png"):
        assert (results / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (results / name).stat().st_size > 10_000
    data = json.loads((results / "results.json").read_text())
    rows = {(row["variant"], row["env"]): row for row in data["rows"]}
    assert set(rows) == {(v, GRID) for v in ("pip-learned", "pip-perfect", "cacla")} | {
        (v, PENDULUM) for v in ("pip-perfect", "cacla")
    }
    for (variant, env_id), row in rows.items():
        assert row["seeds"] == ([0, 1] if env_id == GRID else [0])
        metrics = row["metrics"]
        # the final training return of each seed: the mean of the last 10% of its Monitor rewards (2 of 20, 1 of 3)
        last = 2 if env_id == GRID else 1
        folders = [cwd / "logs" / variant / env_id / f"seed{seed}" for seed in row["seeds"]]
        rewards = [[float(r["r"]) for r in monitor_rows(folder, VARIANTS[variant].algo, env_id)] for folder in folders]
        expected = [np.mean(seed_rewards[-last:]) for seed_rewards in rewards]
        np.testing.assert_allclose(metrics["final_train_return"]["per_seed"], expected)
        top = {GRID: 15, PENDULUM: 100}[env_id]
        for key in ("final_train_return", "final_eval_return", "final_eval_success", "wall_clock_min"):
            stat = metrics[key]
            low, high = stat["ci"]
            assert low <= stat["iqm"] <= high, (key, stat)
            assert 0 <= low and high <= (1 if key == "final_eval_success" else top if "return" in key else 5)
        assert row["claims"] and all(claim["verdict"] for claim in row["claims"])
    assert rows[("pip-learned", GRID)]["claims"][0]["verdict"].startswith("not testable at this scale")
    table = (results / "results.md").read_text()
    for label in ("PIP (learned model)", "PIP (perfect model)", "CACLA", "holds at this scale?", "interquartile mean"):
        assert label in table


@pytest.mark.slow
def test_a_second_invocation_reuses_the_finished_runs(reproduction):
    cwd, _, _ = reproduction
    markers = sorted((cwd / "logs").glob("*/*/seed*/done.json"))
    assert len(markers) == 8
    before = {path: path.stat().st_mtime_ns for path in markers}
    out = reproduce("--algos", "pip-perfect", "cacla", "--seeds", "1", "--episodes-per-env", f"{GRID}=20",
                    "--episodes-per-env", f"{PENDULUM}=3", *COMMON, cwd=cwd).stdout  # fmt: skip
    assert "reused 4 finished runs" in out and "trained 0 runs" in out and "started" not in out
    assert {path: path.stat().st_mtime_ns for path in markers} == before
    # the figures and tables cover every finished run in the log folder, not just the ones asked for
    assert len(json.loads((cwd / "results" / "results.json").read_text())["rows"]) == 5
    plot_only = reproduce("--plot-only", "--log-folder", "logs", "--out", "replotted", cwd=cwd).stdout  # no other flags
    assert "started" not in plot_only and len(json.loads((cwd / "replotted" / "results.json").read_text())["rows"]) == 5
    mismatch = reproduce(*GRID_ARGS[:-1], "21", *COMMON, cwd=cwd, check=False)
    assert mismatch.returncode == 2 and "holds a finished run with other settings" in mismatch.stdout
    assert "seed 0 (20 episodes, 300 steps, finished)" in reproduce(*GRID_ARGS, *COMMON, "--dry-run", cwd=cwd).stdout


def test_plot_only_without_runs(tmp_path, capsys):
    assert reproduce_main(["--plot-only", "--log-folder", str(tmp_path / "none"), "--out", str(tmp_path / "out")]) == 1
    assert "no finished runs" in capsys.readouterr().out
