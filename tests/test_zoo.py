"""
The rl-zoo bridge (``sb3-pip`` / ``python -m sb3_pip``), run as a user runs it: in subprocesses, like rl-zoo's own
tests/test_train.py. One module-scoped log folder (PIP, CACLA and TD3 on both environments, a few hundred steps each,
with TensorBoard and evaluations) serves enjoy, benchmark, plots and video; tuning and the kill-and-resume check have
their own folders.
"""

from __future__ import annotations

import glob
import math
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import pytest
import torch as th
import yaml
from stable_baselines3.common.save_util import load_from_pkl
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_pip import CACLA, PIP
from sb3_pip.cli import main
from sb3_pip.zoo import BUNDLED_ALGOS, BUNDLED_CONFIGS, command_line_names, config_path, evaluate_hyperparams, register
from sb3_pip.zoo.exp_manager import checkpoint_files, deep_merge
from sb3_pip.zoo.samplers import convert_cacla_params, convert_pip_params, sample_cacla_params, sample_pip_params

REPO = Path(__file__).resolve().parents[1]
GRID, PENDULUM = "ContinuousGridWorld-v0", "SparsePendulum-v0"
ENV = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
# a hang guard, not a speed limit: the seven trainings of the module fixture took over 300 s on 2 cores beside other work
TIMEOUT = 600

TINY_RBF_PENDULUM = "features_extractor_class=RBFFeaturesExtractor, features_extractor_kwargs=dict(n_centers=(3, 3, 5))"
TINY_PLANNER = "planner_kwargs=dict(n_particles=8, n_iterations=1, plan_length=3, n_neighbors=4)"

TINY_PIP_GRID = f"policy_kwargs:dict(net_arch=[16], features_extractor_kwargs=dict(n_centers=(5, 5)), {TINY_PLANNER})"

# Grid world: the bundled configurations (only the random steps before planning shortened); pendulum: tiny networks.
# PIP on the pendulum runs two envs in SubprocVecEnv workers.
TRAINING_RUNS: dict[str, list[str]] = {
    f"pip-{PENDULUM}": [
        "--algo", "pip", "--env", PENDULUM, "-n", "300", "--eval-freq", "150", "--eval-episodes", "2",
        "--vec-env", "subproc", "-params", "n_envs:2", "learning_starts:100", "dynamics_kwargs:dict(epochs=5)",
        f"policy_kwargs:dict(net_arch=[16], {TINY_RBF_PENDULUM}, {TINY_PLANNER})",
    ],
    f"pip-{GRID}": [
        "--algo", "pip", "--env", GRID, "-n", "240", "--eval-freq", "120", "--eval-episodes", "2",
        "-params", "learning_starts:100",
    ],
    f"cacla-{GRID}": ["--algo", "cacla", "--env", GRID, "-n", "300", "--eval-freq", "150", "--eval-episodes", "2"],
    f"td3-{GRID}": ["--algo", "td3", "--env", GRID, "-n", "300", "--eval-freq", "150", "--eval-episodes", "2"],
    f"cacla-{PENDULUM}": [
        "--algo", "cacla", "--env", PENDULUM, "-n", "300", "--eval-freq", "150", "--eval-episodes", "2",
        "-params", f"policy_kwargs:dict(net_arch=[16], {TINY_RBF_PENDULUM})",
    ],
    f"td3-{PENDULUM}": [
        "--algo", "td3", "--env", PENDULUM, "-n", "300", "--eval-freq", "150", "--eval-episodes", "2",
        "-params", f"policy_kwargs:dict(net_arch=[16], {TINY_RBF_PENDULUM})",
    ],
}  # fmt: skip
# A second, small PIP run on the grid world (its own TensorBoard folder, a uuid-suffixed log folder): plot-from-file
# needs two runs of an algorithm.
SECOND_PIP_GRID_RUN = [
    "--algo", "pip", "--env", GRID, "-n", "240", "--eval-freq", "120", "--eval-episodes", "2", "-uuid", "-tb", "tb2",
    "--seed", "1", "--log-interval", "1", "-params", "learning_starts:100", "dynamics_kwargs:dict(epochs=5)", TINY_PIP_GRID,
]  # fmt: skip
COMMON_TRAIN_ARGS = ["-tb", "tb", "--seed", "0", "--log-interval", "1"]

EXPECTED_SCALARS = {
    "pip": {"train/critic_loss", "train/dynamics_loss", "planner/best_value", "rollout/ep_rew_mean", "eval/mean_reward"},
    "cacla": {"train/critic_loss", "train/positive_td_fraction", "rollout/ep_rew_mean", "eval/mean_reward"},
    "td3": {"train/critic_loss", "train/actor_loss", "rollout/ep_rew_mean", "eval/mean_reward"},
}


def command(*args: str) -> list[str]:
    return [sys.executable, "-m", "sb3_pip", *args]


def sb3_pip(*args: str, cwd: Path, timeout: float = TIMEOUT) -> str:
    """Run ``python -m sb3_pip ARGS`` in ``cwd``; its output (stdout and stderr), asserting it succeeded."""
    result = subprocess.run(
        command(*args), cwd=cwd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout
    )
    assert result.returncode == 0, f"sb3-pip {' '.join(args)} failed:\n{result.stdout[-6000:]}"
    return result.stdout


def run_jobs(jobs: dict[str, list[list[str]]], cwd: Path, n_parallel: int = 2) -> dict[str, tuple[int, str]]:
    """
    Run jobs, ``n_parallel`` at a time (one per core); a job is a list of ``sb3-pip`` commands run one after the other
    (stopping at the first failure). Returns each job's exit status and output.
    """
    pending = list(jobs.items())
    running: dict[str, tuple[subprocess.Popen, list[list[str]], Path]] = {}
    results: dict[str, tuple[int, str]] = {}
    deadline = time.monotonic() + TIMEOUT

    def start(name: str, commands: list[list[str]]) -> None:
        log = cwd / f"{name}.log"
        with open(log, "a") as file:
            process = subprocess.Popen(command(*commands[0]), cwd=cwd, env=ENV, stdout=file, stderr=subprocess.STDOUT)
        running[name] = (process, commands[1:], log)

    while pending or running:
        while pending and len(running) < n_parallel:
            start(*pending.pop(0))
        for name, (process, rest, log) in list(running.items()):
            if process.poll() is None:
                continue
            del running[name]
            if process.returncode == 0 and rest:
                start(name, rest)
            else:
                results[name] = (process.returncode, log.read_text())
        if time.monotonic() > deadline:
            for process, _, _ in running.values():
                process.kill()
            pytest.fail(f"timed out: {sorted(running)}")
        time.sleep(0.05)
    return results


def output_of(results: dict[str, tuple[int, str]], name: str) -> str:
    returncode, output = results[name]
    assert returncode == 0, f"{name} failed:\n{output[-6000:]}"
    return output


def scalars(path: Path | str) -> dict[str, list[tuple[int, float]]]:
    """The scalars of a TensorBoard run folder or event file: tag -> [(step, value)]."""
    accumulator = EventAccumulator(str(path), size_guidance={"scalars": 0})
    accumulator.Reload()
    return {tag: [(e.step, e.value) for e in accumulator.Scalars(tag)] for tag in accumulator.Tags()["scalars"]}


@pytest.fixture(scope="module")
def zoo_logs(tmp_path_factory) -> Path:
    """A folder with ``logs/`` and ``tb/`` of all TRAINING_RUNS."""
    root = tmp_path_factory.mktemp("zoo")
    jobs = {name: [["train", *args, *COMMON_TRAIN_ARGS]] for name, args in TRAINING_RUNS.items()}
    jobs["second-pip-grid"] = [["train", *SECOND_PIP_GRID_RUN]]
    results = run_jobs(jobs, cwd=root)
    for name in jobs:
        output_of(results, name)
    return root


@pytest.fixture(scope="module")
def zoo_outputs(zoo_logs) -> dict[str, tuple[int, str]]:
    """enjoy, benchmark, plots and video on the shared log folder, two at a time."""
    jobs = {
        "all-plots": [["all-plots", *"-a pip cacla td3 -f logs --no-display -o all -e".split(), GRID, PENDULUM]],
        # plot-from-file needs two runs of each algorithm it shows: PIP on the grid world has two
        "plot-from-file": [
            ["all-plots", "-a", "pip", "-e", GRID, "-f", "logs", "--no-display", "-o", "pip_grid"],
            ["plot-from-file", "-i", "pip_grid", "-o", "curves.png", "--format", "png", "--no-million"],
        ],
        "benchmark": [["benchmark", "-n", "100", "--benchmark-dir", "bench"]],
        "enjoy": [["enjoy", "--algo", "pip", "--env", GRID, "--no-render", "-n", "45", "--deterministic"]],
        "record-video": [["record-video", "--algo", "pip", "--env", GRID, "-n", "20", "-o", "videos"]],
        "plot-train": [["plot-train", "-a", "pip", "-e", GRID, "-f", "logs", "-w", "2"]],
    }
    return run_jobs(jobs, cwd=zoo_logs)


# --- in-process: command line, registration, configurations, samplers ----------------------------------------------


def test_help_lists_the_commands(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    for name in ("train", "enjoy", "record-video", "benchmark", "plot-train", "all-plots", "plot-from-file"):
        assert name in out
    assert main([]) == 2


def test_train_help_is_rl_zoos_with_pip_and_cacla(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["train", "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert "usage: sb3-pip train" in out and "--save-replay-buffer" in out and "--storage" in out
    assert "pip" in out and "cacla" in out


def test_register_fills_rl_zoo_tables():
    import rl_zoo3
    import rl_zoo3.exp_manager
    import rl_zoo3.utils
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    from sb3_pip import RBFFeaturesExtractor

    assert set(register()) == {"pip", "cacla"}
    assert rl_zoo3.ALGOS["pip"] is PIP and rl_zoo3.ALGOS["cacla"] is CACLA
    assert HYPERPARAMS_SAMPLER["pip"] is sample_pip_params and HYPERPARAMS_SAMPLER["cacla"] is sample_cacla_params
    assert HYPERPARAMS_CONVERTER["pip"] is convert_pip_params and HYPERPARAMS_CONVERTER["cacla"] is convert_cacla_params
    register()  # again: harmless
    # rl-zoo's namespaces stay rl-zoo's: sb3-pip evaluates policy_kwargs strings with its own names
    for module in (rl_zoo3.exp_manager, rl_zoo3.utils):
        assert "RBFFeaturesExtractor" not in vars(module)
    policy_kwargs = "dict(features_extractor_class=RBFFeaturesExtractor, activation_fn=nn.ReLU)"
    evaluated = evaluate_hyperparams({"policy_kwargs": policy_kwargs})
    assert evaluated["policy_kwargs"] == {"features_extractor_class": RBFFeaturesExtractor, "activation_fn": th.nn.ReLU}
    # --hyperparams values (rl-zoo's StoreDict evaluates them in rl_zoo3.utils) see the names while a command runs
    with command_line_names():
        assert vars(rl_zoo3.utils)["RBFFeaturesExtractor"] is RBFFeaturesExtractor
        with command_line_names():  # nested (benchmark -> enjoy)
            pass
        assert vars(rl_zoo3.utils)["RBFFeaturesExtractor"] is RBFFeaturesExtractor
    assert "RBFFeaturesExtractor" not in vars(rl_zoo3.utils)


def test_commands_leave_rl_zoo_as_it_was(capsys):
    import rl_zoo3.train
    import rl_zoo3.utils
    from rl_zoo3.exp_manager import ExperimentManager

    from sb3_pip.cli import _BenchmarkSubprocess, _script_builtins

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    assert rl_zoo3.train.ExperimentManager is ExperimentManager
    assert "RBFFeaturesExtractor" not in vars(rl_zoo3.utils)
    # the benchmark script alone gets the subprocess stand-in; its `python enjoy.py ARGS` runs sb3-pip enjoy here
    call = subprocess.call
    script_globals = {"__builtins__": _script_builtins({"subprocess": _BenchmarkSubprocess()})}
    script = "import subprocess\nfrom subprocess import PIPE\nstatus = subprocess.call(['python', 'enjoy.py', '--help'])"
    exec(script, script_globals)
    assert isinstance(script_globals["subprocess"], _BenchmarkSubprocess) and script_globals["PIPE"] == subprocess.PIPE
    assert script_globals["status"] == 0 and "usage: sb3-pip enjoy" in capsys.readouterr().out
    assert subprocess.call is call


# Table I of the paper: (critic layers, RBF units, buffer, episode budget in steps, PSO settings, TD3 tau, noise std in
# action units, half action range).
TABLE_I = {
    GRID: dict(
        net_arch=[64, 64, 32], n_centers=(10, 10), buffer_size=150_000, n_timesteps=20_000 * 15, tau=0.05, noise=0.01,
        half_range=0.1, pso=dict(n_particles=50, n_iterations=3, c1=0.5, c2=0.5, w=0.3, n_neighbors=20, plan_length=10),
    ),
    PENDULUM: dict(
        net_arch=[1024, 512, 256], n_centers=(5, 5, 17), buffer_size=1_000_000, n_timesteps=20_000 * 100, tau=1.0,
        noise=0.5, half_range=2.0,
        pso=dict(n_particles=50, n_iterations=3, c1=1.4, c2=1.4, w=0.7, n_neighbors=20, plan_length=5),
    ),
}  # fmt: skip


def _config(algo: str, env_id: str) -> dict:
    return evaluate_hyperparams(yaml.safe_load(config_path(algo).read_text())[env_id])


def test_bundled_configs_are_shipped_and_numeric():
    assert set(BUNDLED_ALGOS) == {"pip", "cacla", "td3", "sac"}
    assert set(BUNDLED_CONFIGS) == {*BUNDLED_ALGOS, "pip_paper"}
    for algo in BUNDLED_CONFIGS:
        assert config_path(algo) == REPO / "zoo_configs" / f"{algo}.yml"  # editable install: the repository's files
        config = yaml.safe_load(config_path(algo).read_text())
        assert set(config) == ({GRID, PENDULUM, "default"} if algo in ("pip", "cacla") else {GRID, PENDULUM})
        if "default" in config:  # any other environment gets the library's defaults
            assert config["default"] == {"n_timesteps": 10_000, "policy": "MlpPolicy"}
        for hyperparams in config.values():
            for key, value in hyperparams.items():
                if key not in ("policy", "policy_kwargs", "noise_type", "dynamics_model", "train_freq", "reward_model"):
                    # dynamics_kwargs is a YAML mapping of numbers (its fit settings), never a string YAML misread
                    entries = value.values() if key == "dynamics_kwargs" else [value]
                    assert all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in entries), (algo, key, value)


@pytest.mark.parametrize("env_id", [GRID, PENDULUM])
def test_bundled_configs_follow_table_i(env_id):
    from sb3_pip import RBFFeaturesExtractor

    table = TABLE_I[env_id]
    for algo in ("pip_paper", "cacla", "td3"):
        hp = _config(algo, env_id)
        assert hp["n_timesteps"] == table["n_timesteps"]
        assert hp["buffer_size"] == table["buffer_size"] and hp["batch_size"] == 256
        assert hp["gamma"] == 0.95 and hp["learning_rate"] == 0.001
        kwargs = hp["policy_kwargs"]
        assert kwargs["features_extractor_class"] is RBFFeaturesExtractor
        assert kwargs["features_extractor_kwargs"] == {"n_centers": table["n_centers"]}
        net_arch = kwargs["net_arch"]
        assert net_arch == (dict(pi=table["net_arch"], qf=table["net_arch"]) if algo == "td3" else table["net_arch"])
        if algo != "pip_paper":  # noise_std is in SB3's scaled action units
            assert hp["noise_type"] == "normal"
            assert math.isclose(hp["noise_std"] * table["half_range"], table["noise"])
    paper = _config("pip_paper", env_id)
    assert paper["policy_kwargs"]["planner_kwargs"] == table["pso"]
    assert paper["gradient_steps"] == 1 and paper["tau"] == 1.0 and paper["dynamics_model"] == "learned"
    td3 = _config("td3", env_id)
    assert td3["tau"] == table["tau"] and td3["target_policy_noise"] == 0.0
    sac = _config("sac", env_id)
    assert sac == {"n_timesteps": table["n_timesteps"], "policy": "MlpPolicy", "gamma": 0.95}


#: the settings of a configuration that SB3's off-policy algorithms keep under their own name
_SB3_ATTRIBUTES = (
    "gamma",
    "learning_starts",
    "batch_size",
    "buffer_size",
    "tau",
    "gradient_steps",
    "n_steps",
)


@pytest.mark.parametrize("env_id", sorted(set(yaml.safe_load(config_path("pip").read_text())) - {"default"}))
def test_each_pip_yml_section_builds_the_model_it_describes(env_id, tmp_path):
    """``--algo pip --env ENV`` gets a model with its section's settings: the bridge's ExperimentManager builds it
    from pip.yml as ``sb3-pip train`` does (a setting PIP does not take fails here), and each setting reaches it."""
    import argparse

    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

    from sb3_pip.zoo.exp_manager import ZooExperimentManager

    register()
    section = _config("pip", env_id)
    manager = ZooExperimentManager(
        argparse.Namespace(), "pip", env_id, str(tmp_path), config=str(config_path("pip")), seed=0, verbose=0
    )
    model, _ = manager.setup_experiment()
    assert isinstance(model, PIP) and model.n_envs == section.get("n_envs", 1)
    for key in set(_SB3_ATTRIBUTES) & set(section):
        assert getattr(model, key) == section[key], key
    if "learning_rate" in section:  # a constant schedule
        assert model.lr_schedule(1.0) == model.lr_schedule(0.0) == section["learning_rate"]
    if "train_freq" in section:
        frequency, unit = section["train_freq"]
        assert model.train_freq == TrainFreq(frequency, TrainFrequencyUnit(unit))
    kwargs = section.get("policy_kwargs", {})
    if "features_extractor_class" in kwargs:
        extractor = model.policy.critic.features_extractor
        assert isinstance(extractor, kwargs["features_extractor_class"])
        assert extractor.n_centers == kwargs["features_extractor_kwargs"]["n_centers"]
    for name, value in kwargs.get("planner_kwargs", {}).items():
        assert getattr(model.policy.planner, name) == value, name
    model.env.close()


def test_pip_sampler_and_converter():
    params = dict(n_particles=10, n_iterations=2, plan_length=5, c1=0.5, c2=1.5, w=0.3, n_neighbors=50)
    params.update(learning_rate=3e-4, gradient_steps=4)
    trial = optuna.trial.FixedTrial(params)
    sampled = sample_pip_params(trial, 1, 1, {})
    assert sampled == convert_pip_params(params)
    assert sampled["learning_rate"] == 3e-4 and sampled["gradient_steps"] == 4
    planner = sampled["policy_kwargs"]["planner_kwargs"]
    assert planner == dict(n_particles=10, n_iterations=2, plan_length=5, c1=0.5, c2=1.5, w=0.3, n_neighbors=10)
    # merged into the configuration's policy_kwargs, the features and the critic stay
    merged = deep_merge(_config("pip", GRID)["policy_kwargs"], sampled["policy_kwargs"])
    assert merged["net_arch"] == [64, 64, 32] and merged["features_extractor_kwargs"] == {"n_centers": (10, 10)}
    assert merged["planner_kwargs"] == planner


def test_cacla_sampler_and_converter():
    trial = optuna.trial.FixedTrial({"noise_std": 0.2, "learning_rate": 1e-3})
    sampled = sample_cacla_params(trial, 2, 1, {})
    assert sampled["learning_rate"] == 1e-3
    np.testing.assert_allclose(sampled["action_noise"]._sigma, [0.2, 0.2])
    assert convert_cacla_params(trial.params) == {"learning_rate": 1e-3, "noise_type": "normal", "noise_std": 0.2}


def test_checkpoint_files():
    run = Path("logs/pip/X_1")
    assert checkpoint_files(run / "rl_model_300_steps.zip") == (300, run / "rl_model_replay_buffer_300_steps.pkl")
    assert checkpoint_files("logs/pip/X_1/X.zip") is None


# --- subprocesses on the shared log folder ---------------------------------------------------------------------------


@pytest.mark.slow
def test_training_runs_write_models_and_evaluations(zoo_logs):
    for name, args in TRAINING_RUNS.items():
        algo, env_id = name.split("-", 1)
        run = zoo_logs / "logs" / algo / f"{env_id}_1"
        assert (run / f"{env_id}.zip").is_file() and (run / "best_model.zip").is_file()
        evaluations = np.load(run / "evaluations.npz")
        assert len(evaluations["timesteps"]) == 2 and np.all(np.isfinite(evaluations["results"]))
        config = yaml.load((run / env_id / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
        assert config["n_timesteps"] == int(args[args.index("-n") + 1])  # the -n asked for, not the config's
        assert (run / "tensorboard_run.txt").read_text().strip() == str(zoo_logs / "tb" / env_id / f"{algo.upper()}_1")
    pip_pendulum = PIP.load(zoo_logs / "logs" / "pip" / f"{PENDULUM}_1" / f"{PENDULUM}.zip")
    # two envs: PIP's train_freq of one episode becomes 100 steps of both envs, and SB3 stops at a rollout's end
    assert pip_pendulum.n_envs == 2 and pip_pendulum.num_timesteps == 400


@pytest.mark.slow
def test_tensorboard_scalars(zoo_logs):
    for name in TRAINING_RUNS:
        algo, env_id = name.split("-", 1)
        assert sorted(p.name for p in (zoo_logs / "tb" / env_id).iterdir()) == ["CACLA_1", "PIP_1", "TD3_1"]
        logged = scalars(zoo_logs / "tb" / env_id / f"{algo.upper()}_1")
        missing = EXPECTED_SCALARS[algo] - set(logged)
        assert not missing, f"{name}: {sorted(missing)} not in {sorted(logged)}"
        for tag in EXPECTED_SCALARS[algo]:
            values = [value for _, value in logged[tag]]
            assert values and all(math.isfinite(v) for v in values), (name, tag, values)


@pytest.mark.slow
def test_enjoy(zoo_logs, zoo_outputs):
    out = output_of(zoo_outputs, "enjoy")
    assert f"Loading logs/pip/{GRID}_1/{GRID}.zip" in out  # -f logs is the bridge's default
    assert "3 Episodes" in out and "Mean reward" in out


@pytest.mark.slow
def test_train_with_vec_normalize_saves_the_normaliser_and_enjoy_uses_it(tmp_path):
    # rl-zoo's usual switch: PIP inverts the normaliser, so its model, critic and planner see the grid's own box
    sb3_pip(
        "train", "--algo", "pip", "--env", GRID, "-n", "300", "--hyperparams", "normalize:True", "-f", "logs", cwd=tmp_path
    )
    run = tmp_path / "logs" / "pip" / f"{GRID}_1"
    assert (run / GRID / "vecnormalize.pkl").is_file()
    model = PIP.load(run / f"{GRID}.zip")
    assert model.policy.obs_unnormalizer.active  # saved with the statistics it was trained under
    out = sb3_pip("enjoy", "--algo", "pip", "--env", GRID, "--no-render", "-n", "30", "--deterministic", cwd=tmp_path)
    assert "Loading running average" in out and "Mean reward" in out


@pytest.mark.slow
def test_train_and_enjoy_on_dict_observations_with_the_default_section(tmp_path):
    # a DeepMind Control id through shimmy: Dict observations, and no section of its own in pip.yml
    pytest.importorskip("shimmy")
    pytest.importorskip("dm_control")
    env_id = "dm_control/ball_in_cup-catch-v0"
    common = ("--algo", "pip", "--env", env_id, "--gym-packages", "shimmy")
    out = sb3_pip("train", *common, "-n", "300", "--hyperparams", "learning_starts:200", "-f", "logs", cwd=tmp_path)
    assert "Using 'default' hyperparameters" in out
    sb3_pip("enjoy", *common, "--no-render", "-n", "30", "--deterministic", cwd=tmp_path)  # acts on Dict observations


@pytest.mark.slow
def test_benchmark(zoo_logs, zoo_outputs):
    out = output_of(zoo_outputs, "benchmark")
    assert "Error during evaluation" not in out
    table = (zoo_logs / "bench" / "benchmark.md").read_text()
    lines = [line for line in table.splitlines() if line.startswith("|")]
    header = [cell.strip() for cell in lines[0].strip("|").split("|")]
    rows = [dict(zip(header, (cell.strip() for cell in line.strip("|").split("|")), strict=True)) for line in lines[2:]]
    found = {(row["algo"], row["env_id"]): row for row in rows}
    for algo in ("pip", "cacla", "td3"):
        for env_id in (GRID, PENDULUM):
            row = found[(algo, env_id)]
            assert int(row["eval_episodes"]) >= 1 and math.isfinite(float(row["mean_reward"])), table


@pytest.mark.slow
def test_all_plots(zoo_logs, zoo_outputs):
    out = output_of(zoo_outputs, "all-plots")
    table = out[out.index("# results_table") :]
    header = [cell.strip() for cell in table.splitlines()[1].strip("|").split("|")]
    assert header == ["Environments", "PIP", "CACLA", "TD3"]
    for env_id in (GRID, PENDULUM):
        row = next(line for line in table.splitlines() if line.startswith(f"|{env_id}"))
        assert "0.0 +/- 0.0" not in row, table  # rl-zoo's placeholder where a run has no evaluations
    results = pickle.loads((zoo_logs / "all.pkl").read_bytes())
    assert set(results[GRID]) == {"PIP-logs", "CACLA-logs", "TD3-logs"}
    assert len(results[GRID]["PIP-logs"]["last_evals"]) == 2  # both PIP runs on the grid world


@pytest.mark.slow
def test_plot_from_file_and_plot_train(zoo_logs, zoo_outputs):
    output_of(zoo_outputs, "plot-from-file")
    assert (zoo_logs / "curves.png").stat().st_size > 0
    output_of(zoo_outputs, "plot-train")


@pytest.mark.slow
def test_record_video(zoo_logs, zoo_outputs):
    output_of(zoo_outputs, "record-video")
    videos = list((zoo_logs / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0


# --- tuning and faults ----------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_optimize_two_workers_share_a_journal(tmp_path):
    storage, study_name = "study.log", "pip-grid"
    args = [
        "train", "--algo", "pip", "--env", GRID, "-n", "150", "-optimize", "--n-trials", "1", "--storage", storage,
        "--study-name", study_name, "--sampler", "random", "--no-optim-plots", "--n-evaluations", "1",
        "--eval-episodes", "1", "--optimization-log-path", "trials", "-params", "learning_starts:50",
        "dynamics_kwargs:dict(epochs=2)",
    ]  # fmt: skip
    results = run_jobs({f"worker{i}": [[*args, "--seed", str(i)]] for i in (1, 2)}, cwd=tmp_path)
    assert all("Number of finished trials" in output_of(results, name) for name in results)
    journal = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(tmp_path / storage)))
    trials = optuna.load_study(study_name=study_name, storage=journal).trials
    assert [t.state for t in trials] == [optuna.trial.TrialState.COMPLETE] * 2
    assert trials[0].params != trials[1].params
    for trial in trials:  # each trial's model: the sampled planner and critic training inside the configured policy_kwargs
        model = PIP.load(tmp_path / "trials" / f"trial_{trial.number}" / "best_model.zip")
        expected = convert_pip_params(trial.params)
        assert model.learning_rate == expected["learning_rate"] and model.gradient_steps == expected["gradient_steps"]
        assert model.policy_kwargs["planner_kwargs"] == expected["policy_kwargs"]["planner_kwargs"]
        assert model.policy_kwargs["net_arch"] == [64, 64, 32]
        assert model.policy_kwargs["features_extractor_kwargs"] == {"n_centers": (10, 10)}

    # a trial's hyperparameters, loaded back: the trial's planner inside the configuration's policy_kwargs
    sb3_pip(
        "train", "--algo", "pip", "--env", GRID, "-n", "20", "--eval-freq", "-1", "--storage", storage,
        "--study-name", study_name, "--trial-id", "1", "-f", "trial_logs", cwd=tmp_path,
    )  # fmt: skip
    config_file = tmp_path / "trial_logs" / "pip" / f"{GRID}_1" / GRID / "config.yml"
    config = yaml.load(config_file.read_text(), Loader=yaml.UnsafeLoader)
    expected = convert_pip_params(trials[1].params)
    assert config["learning_rate"] == expected["learning_rate"]
    assert config["policy_kwargs"]["planner_kwargs"] == expected["policy_kwargs"]["planner_kwargs"]
    assert config["policy_kwargs"]["net_arch"] == [64, 64, 32]
    assert config["policy_kwargs"]["features_extractor_kwargs"] == {"n_centers": (10, 10)}


@pytest.mark.slow
def test_sigkill_and_resume_from_checkpoint(tmp_path):
    args = [
        "train", "--algo", "pip", "--env", GRID, "-tb", "tb", "--eval-freq", "-1", "--seed", "0", "--log-interval", "1",
        "--save-freq", "60", "--save-replay-buffer", "-params", "learning_starts:50", "dynamics_kwargs:dict(epochs=2)",
        TINY_PIP_GRID,
    ]  # fmt: skip
    run = tmp_path / "logs" / "pip" / f"{GRID}_1"
    with open(tmp_path / "killed.log", "w") as log:
        process = subprocess.Popen(command(*args, "-n", "100000"), cwd=tmp_path, env=ENV, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while not glob.glob(str(run / "rl_model_*_steps.zip")):
            assert process.poll() is None, (tmp_path / "killed.log").read_text()[-6000:]
            assert time.monotonic() < deadline, "no checkpoint after 120 s"
            time.sleep(0.05)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    assert process.returncode == -signal.SIGKILL
    assert not (run / f"{GRID}.zip").exists()  # killed mid-way

    checkpoints = sorted(glob.glob(str(run / "rl_model_*_steps.zip")), key=lambda path: checkpoint_files(path)[0])
    steps, buffer_path = checkpoint_files(checkpoints[-1])
    assert load_from_pkl(buffer_path).pos == steps  # the checkpoint's buffer holds all its steps
    total = steps + 90
    out = sb3_pip(*args, "-n", str(total), "-i", os.path.relpath(checkpoints[-1], tmp_path), cwd=tmp_path)
    assert f"Loaded replay buffer {os.path.relpath(buffer_path, tmp_path)} ({steps} transitions)" in out
    assert f"Continuing training from step {steps} to step {total}" in out
    assert "dynamics model fitted" not in out  # the learned model came with the checkpoint
    assert "dynamics model fitted" in (tmp_path / "killed.log").read_text()

    resumed = tmp_path / "logs" / "pip" / f"{GRID}_2"
    model = PIP.load(resumed / f"{GRID}.zip")
    assert model.num_timesteps == total
    buffer = load_from_pkl(resumed / "replay_buffer.pkl")
    assert buffer.pos == total and not buffer.full
    # the same TensorBoard run goes on: one run folder, the resumed process's events start after the checkpoint
    tb_run = tmp_path / "tb" / GRID / "PIP_1"
    assert [p.name for p in (tmp_path / "tb" / GRID).iterdir()] == ["PIP_1"]
    assert (resumed / "tensorboard_run.txt").read_text().strip() == str(tb_run)
    event_files = sorted(tb_run.glob("events.out.tfevents.*"), key=lambda p: p.stat().st_mtime)
    assert len(event_files) == 2
    resumed_steps = [step for _, events in scalars(event_files[-1]).items() for step, _ in events]
    assert resumed_steps and min(resumed_steps) > steps and max(resumed_steps) == total
    assert "rollout/ep_rew_mean" in scalars(event_files[-1])


@pytest.mark.slow
@pytest.mark.xdist_group("in_tree_build")  # pip builds the repository in its own folder: one build at a time
def test_non_editable_install_ships_the_configs(tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, *"-m pip install --quiet --no-deps --no-build-isolation --target".split(), str(target), str(REPO)],
        check=True,
        cwd=tmp_path,
    )
    configs = target / "sb3_pip" / "zoo" / "configs"
    assert {p.name for p in configs.glob("*.yml")} == {f"{algo}.yml" for algo in BUNDLED_CONFIGS}
    assert (target / "bin" / "sb3-pip").is_file()
    code = "from sb3_pip.zoo import config_path; print(config_path('pip'))"
    env = {**ENV, "PYTHONPATH": str(target)}
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=tmp_path, env=env)
    assert out.stdout.strip() == str(configs / "pip.yml")
