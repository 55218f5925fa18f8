"""The task-suite benchmark (benchmarks/task_suite.py) and the pipeline's budgets in environment steps."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from sb3_pip.experiments import AlgoConfig, LocalLauncher, RunResult, RunSpec, execute, plan, run

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "task_suite.py"


@pytest.fixture(scope="module")
def suite():
    spec = importlib.util.spec_from_file_location("task_suite", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


# --- the pipeline: a budget in steps --------------------------------------------------------------------------------


def _step_spec(tmp_path, steps=60, every=25, algo="sac", config=None) -> RunSpec:
    config = config or AlgoConfig("sac", hyperparams={"learning_starts": 10, "policy_kwargs": {"net_arch": [8]}})
    return RunSpec(
        algo, "Pendulum-v1", 0, None, None, 2, config, tmp_path / f"{algo}.json", steps=steps, eval_every_steps=every
    )


@pytest.mark.slow
def test_a_run_budgeted_in_steps_evaluates_every_k_steps_and_at_the_end(tmp_path):
    spec = _step_spec(tmp_path)
    assert spec.budget == "60 steps" and spec.counts_steps
    settings = spec.identity()
    assert settings["steps"] == 60 and settings["eval_every_steps"] == 25 and "episodes" not in settings
    lines = []
    (record,), failed = run([spec], LocalLauncher(1), lines.append)
    assert failed == [] and lines[0] == f"started {spec.name} (60 steps)"
    assert record["steps_done"] == record["timesteps"] == 60 and record["episodes_done"] == 0
    assert [(e["step"], e["timesteps"]) for e in record["evals"]] == [(25, 25), (50, 50), (60, 60)]
    for point in record["evals"]:
        assert len(point["returns"]) == 2
        assert point["mean_return"] == pytest.approx(np.mean(point["returns"]))
        assert point["std_return"] == pytest.approx(np.std(point["returns"]))
    result = RunResult.from_record(record)
    assert result.eval_curve("return", "steps")[0].tolist() == [25, 50, 60]
    assert plan([spec]).reused and [s for s, _ in plan([_step_spec(tmp_path, steps=70)]).conflicts]


def test_an_episode_budgeted_run_has_no_step_curve(tmp_path):
    config = AlgoConfig("sac", hyperparams={"learning_starts": 10, "policy_kwargs": {"net_arch": [8]}})
    spec = RunSpec("sac", "ContinuousGridWorld-v0", 0, 2, 1, 1, config, tmp_path / "sac.json")
    assert spec.budget == "2 episodes" and "steps" not in spec.identity()
    with pytest.raises(ValueError, match="budgeted in episodes"):
        RunResult.from_record(execute(spec)).eval_curve("return", "steps")


def test_a_run_has_one_budget(tmp_path):
    config = AlgoConfig("sac")
    with pytest.raises(ValueError, match="budget"):
        RunSpec("sac", "Pendulum-v1", 0, 5, 1, 1, config, tmp_path / "a.json", steps=100, eval_every_steps=10)
    with pytest.raises(ValueError, match="eval_every_steps"):
        RunSpec("sac", "Pendulum-v1", 0, None, None, 1, config, tmp_path / "a.json", steps=100)
    with pytest.raises(ValueError, match="'sb3' trainer"):
        RunSpec("sac", "Pendulum-v1", 0, None, None, 1, config, tmp_path / "a.json", "zoo", steps=100, eval_every_steps=10)


# --- the benchmark end to end ---------------------------------------------------------------------------------------


@pytest.mark.slow
def test_the_suite_runs_summarizes_and_resumes(suite, tmp_path, capsys):
    argv = ["--tasks", "Pendulum-v1", "DMCPendulumSwingup-v0", "--algos", "pip", "sac", "--steps-scale", "0.002",
            "--evals", "2", "--eval-episodes", "1", "--seeds", "1", "--jobs", "1", "--out", str(tmp_path)]  # fmt: skip
    result = suite.main(argv)
    printed = json.loads(capsys.readouterr().out)  # stdout holds the JSON only
    assert printed == json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))

    files = {f"{a}__{t}__seed0.json" for a in ("pip", "sac") for t in ("Pendulum-v1", "DMCPendulumSwingup-v0")}
    assert set(result["ran"]) == files and result["reused"] == []
    runs = {(r["algo"], r["env"]): r for r in result["runs"]}
    for (_, env_id), record in runs.items():
        # DeepMind Control: 200,000 x 0.002 = 400 simulator steps, 200 agent steps
        steps, every = (20, 10) if env_id == "Pendulum-v1" else (200, 100)
        assert record["steps"] == record["steps_done"] == steps and record["eval_every_steps"] == every
        assert [e["step"] for e in record["evals"]] == [every, steps] and len(record["evals"][0]["returns"]) == 1
        if env_id == "Pendulum-v1":
            assert "action_repeat" not in record and "simulator_steps" not in record
        else:  # the record says its unit
            assert (record["action_repeat"], record["simulator_steps"], record["eval_every_simulator_steps"]) == (2, 400, 200)
    # PIP updates once per episode, and its learn() stops at the budget inside its first episode, as SAC's does
    assert runs["pip", "Pendulum-v1"]["timesteps"] == 20 and runs["sac", "Pendulum-v1"]["timesteps"] == 20
    for env_id in ("Pendulum-v1", "DMCPendulumSwingup-v0"):
        assert (tmp_path / f"{env_id}.png").stat().st_size > 0
        task = result["tasks"][env_id]
        assert [row["algo"] for row in task["rows"]] == ["pip", "sac"]
    swingup = result["tasks"]["DMCPendulumSwingup-v0"]
    assert (swingup["unit"], swingup["steps"], swingup["agent_steps"], swingup["eval_every_steps"]) == (
        "simulator steps", 400, 200, 200)  # fmt: skip
    assert [r["label"] for r in swingup["references"]] == [
        "TD-MPC2 (published)", "DreamerV3 (published)", "MR.Q (published)", "SimbaV2, UTD 2 (published)",
        "BRO, replay ratio 10 (published)", "SAC (published)",
    ]  # fmt: skip
    assert result["tasks"]["Pendulum-v1"]["references"] == [] and result["tasks"]["Pendulum-v1"]["unit"] == "environment steps"
    assert [(t["env"], t["steps"], t["agent_steps"], t["result"]) for t in result["targets"]] == [
        ("Pendulum-v1", 20, 20, "missed"),
        ("DMCPendulumSwingup-v0", 400, 200, "missed"),
    ]
    summary = (tmp_path / "summary.md").read_text(encoding="utf-8")
    assert "## DMCPendulumSwingup-v0" in summary and "| TD-MPC2 (published) | 3 | - | - | 724.0 | 824.5 | - | - |" in summary
    assert "400 simulator steps, evaluated every 200 on 1 episode (200 agent steps at action repeat 2, every 100)" in summary
    assert "eval return at 100,000 (x 0.002: 200) simulator steps" in summary
    assert "## Targets of PIP" in summary and "scaled by --steps-scale 0.002" in summary

    mtimes = {name: (tmp_path / name).stat().st_mtime_ns for name in files}
    again = suite.main(argv)
    capsys.readouterr()
    assert again["ran"] == [] and set(again["reused"]) == files
    assert {name: (tmp_path / name).stat().st_mtime_ns for name in files} == mtimes
    assert again["tasks"] == result["tasks"]


def test_the_default_runs(suite, tmp_path):
    args = suite._parser().parse_args(["--out", str(tmp_path)])
    specs, skipped = suite.build_specs(args)
    seeds = {}
    for spec in specs:
        seeds[spec.algo, spec.env_id] = seeds.get((spec.algo, spec.env_id), 0) + 1
    dmc = [env_id for env_id in suite.TASKS if env_id.startswith("DMC")]
    assert set(dmc) == set(suite.DMC_TASKS) and len(dmc) == 9
    for env_id in suite.TASKS:
        assert seeds["pip", env_id] == 3
        for algo in ("sac", "td3"):
            assert seeds[algo, env_id] == (1 if env_id in dmc else 3)
        # CrossQ's DeepMind Control rows are dropped; it runs on the others
        assert seeds.get(("crossq", env_id), 0) == (0 if env_id in dmc else 3)
    assert {env for algo, env in seeds if algo == "sac-zoo"} == {"MountainCarContinuous-v0", "Pendulum-v1"}
    assert len(skipped) == 13 + 9 and "sac-zoo@DMCPendulumSwingup-v0" in skipped and "crossq@DMCWalkerWalk-v0" in skipped
    # what a run trains for: agent steps (on DeepMind Control half the task's simulator steps)
    budgets = {spec.env_id: (spec.steps, spec.eval_every_steps, spec.eval_episodes) for spec in specs}
    assert budgets == {
        "MountainCarContinuous-v0": (20_000, 2_000, 10),
        "Pendulum-v1": (10_000, 1_000, 10),
        "DMCPendulumSwingup-v0": (100_000, 10_000, 10),
        "DMCCartpoleSwingupSparse-v0": (100_000, 10_000, 10),
        **dict.fromkeys(dmc[2:], (50_000, 5_000, 10)),
        "SparsePendulum-v0": (25_000, 1_000, 10),
        "ContinuousGridWorld-v0": (6_000, 150, 10),
        "InvertedDoublePendulum-v5": (20_000, 2_000, 10),
        "Hopper-v5": (100_000, 10_000, 10),
    }
    simulator = {spec.env_id: (spec.settings["simulator_steps"], spec.settings["eval_every_simulator_steps"])
                 for spec in specs if spec.env_id in dmc}  # fmt: skip
    assert simulator["DMCPendulumSwingup-v0"] == (200_000, 20_000) and simulator["DMCWalkerWalk-v0"] == (100_000, 10_000)
    assert {spec.settings["action_repeat"] for spec in specs if spec.env_id in dmc} == {2}
    # a checkpoint at least every 10,000 of the task's steps (5,000 agent steps on DeepMind Control), not a setting
    every = {spec.env_id: spec.checkpoint_every_steps for spec in specs}
    assert every["DMCPendulumSwingup-v0"] == every["DMCWalkerWalk-v0"] == 5_000 and every["Hopper-v5"] == 10_000
    assert all("checkpoint_every_steps" not in spec.identity() for spec in specs)
    confs = {(spec.algo, spec.env_id): spec.settings["conf_file"] for spec in specs}
    assert confs["pip", "SparsePendulum-v0"] == confs["pip", "ContinuousGridWorld-v0"] == "zoo_configs/pip.yml"
    # one configuration: the library's defaults on every other task
    others = [env_id for env_id in suite.TASKS if env_id not in ("SparsePendulum-v0", "ContinuousGridWorld-v0")]
    assert all(confs["pip", env_id] is None for env_id in others)
    assert confs["sac", "Pendulum-v1"] is None
    assert confs["sac-zoo", "MountainCarContinuous-v0"] == "rl_zoo3/hyperparams/sac.yml"
    assert all(spec.config.hyperparams == {} and spec.config.policy_kwargs == {} for spec in specs)


def test_the_algorithms_build(suite):
    import gymnasium as gym
    from sb3_contrib import CrossQ
    from stable_baselines3 import SAC

    from sb3_pip.experiments.training import algorithm_class, build_model

    assert algorithm_class("crossq") is CrossQ
    env = gym.make("MountainCarContinuous-v0")
    config, _ = suite.algo_config("sac-zoo", "MountainCarContinuous-v0")
    model = build_model(config, "MountainCarContinuous-v0", env, seed=0)
    assert isinstance(model, SAC) and model.use_sde and model.gamma == 0.9999 and model.batch_size == 512
    assert suite.algo_config("sac-zoo", "SparsePendulum-v0") == (None, None)


TRIAL_CONFS = sorted((SCRIPT.parent / "configs").glob("*.yml"))


@pytest.mark.parametrize("conf", TRIAL_CONFS, ids=lambda path: path.stem)
def test_trial_configurations_build_pip_on_their_tasks(suite, conf):
    """Each trial file of benchmarks/configs/ (``--pip-conf``) builds PIP on each of its tasks with the values it says,
    at the suite's budget, and the task-suite page gives its command."""
    import gymnasium as gym
    import yaml

    from sb3_pip import PIP
    from sb3_pip.experiments.hyperparams import read_section
    from sb3_pip.experiments.training import build_model

    sections = yaml.safe_load(conf.read_text())
    assert sections and set(sections) <= set(suite.TASKS), conf.name
    for env_id, section in sections.items():
        task = suite.TASKS[env_id]
        assert section["n_timesteps"] == task.agent_steps(task.steps), (conf.name, env_id)  # rl-zoo counts agent steps
        config, name = suite.algo_config("pip", env_id, str(conf))
        assert name == str(conf) and read_section(config.conf_file, env_id) == section
        env = gym.make(env_id)
        try:
            model = build_model(config, env_id, env, seed=0)
        finally:
            env.close()
        assert isinstance(model, PIP)
        for key, value in section.items():
            if key not in ("n_timesteps", "policy", "policy_kwargs"):
                assert getattr(model, key) == value, (conf.name, key)
    assert f"benchmarks/configs/{conf.name}" in (SCRIPT.parents[1] / "docs" / "task_suite.md").read_text()


def test_pip_conf_gives_pip_its_sections_and_the_defaults_elsewhere(suite, tmp_path):
    import gymnasium as gym

    from sb3_pip.experiments.training import build_model

    conf = tmp_path / "trial.yml"
    conf.write_text("Pendulum-v1:\n  policy: MlpPolicy\n  intrinsic_reward: 0.5\n")
    config, name = suite.algo_config("pip", "Pendulum-v1", str(conf))
    assert name == str(conf) and config.conf_file == str(conf)
    assert build_model(config, "Pendulum-v1", gym.make("Pendulum-v1"), seed=0).intrinsic_reward == 0.5
    # a task the file has no section for: PIP's defaults (not the bundled pip.yml's section)
    assert suite.algo_config("pip", "MountainCarContinuous-v0", str(conf)) == (AlgoConfig("pip"), None)
    specs, _ = suite.build_specs(
        suite._parser().parse_args(["--tasks", "Pendulum-v1", "--algos", "pip", "--pip-conf", str(conf)])
    )
    assert {spec.identity()["conf_file"] for spec in specs} == {str(conf)}
    with pytest.raises(SystemExit):
        suite.main(["--pip-conf", str(tmp_path / "missing.yml"), "--plot-only", "--out", str(tmp_path)])


# --- summaries and targets on hand-made records ---------------------------------------------------------------------


def _record(env_id, seed, evals, algo="pip", wall=30.0, eval_wall=10.0):
    """A record with evaluations ``(step, per-episode returns)``."""
    points = [{"step": s, "mean_return": float(np.mean(r)), "returns": list(r)} for s, r in evals]
    return {"algo": algo, "env": env_id, "seed": seed, "steps_done": evals[-1][0], "evals": points,
            "wall_clock_s": wall, "eval_wall_clock_s": eval_wall}  # fmt: skip


def test_targets(suite):
    mountain_car, pendulum, swingup = suite.TARGETS[:3]
    car = [_record("MountainCarContinuous-v0", k, [(10_000, [0.0]), (20_000, [v])]) for k, v in enumerate((95, 92, 91))]
    check = suite.check_target(mountain_car, car)
    assert check["result"] == "met" and check["per_seed"] == [95, 92, 91] and check["mean"] == pytest.approx(92.667, abs=1e-3)
    car[2]["evals"][-1]["mean_return"] = 85.0  # one seed short: every seed must reach it
    assert suite.check_target(mountain_car, car)["result"] == "missed"
    assert suite.check_target(mountain_car, car[:0])["result"] == "not measured"
    assert suite.check_target(mountain_car, [_record("MountainCarContinuous-v0", 0, [(10_000, [99])])])["result"] == (
        "not measured"
    )
    assert suite.check_target(mountain_car, car, algo="sac")["result"] == "not measured"

    # the mean reaches -180; one episode below -400 fails it in the last two evaluations, not before
    early_bad = [(8_000, [-450, -100]), (9_000, [-170, -160]), (10_000, [-170, -150])]
    check = suite.check_target(pendulum, [_record("Pendulum-v1", 0, early_bad)])
    assert check["result"] == "met" and check["lowest_episode"] == -170 and check["mean"] == -160
    late_bad = [(8_000, [-150]), (9_000, [-401, -100]), (10_000, [-170, -150])]
    assert suite.check_target(pendulum, [_record("Pendulum-v1", 0, late_bad)])["result"] == "missed"
    too_low = [(9_000, [-170]), (10_000, [-200, -170])]
    assert suite.check_target(pendulum, [_record("Pendulum-v1", 0, too_low)])["result"] == "missed"

    # the mean over seeds; the step scaled as the budgets, in simulator steps: 200,000 x 0.0005 = 100, agent step 50
    runs = [_record("DMCPendulumSwingup-v0", k, [(50, [v])]) for k, v in enumerate((700, 810))]
    check = suite.check_target(swingup, runs, steps_scale=0.0005)
    assert check["result"] == "met" and (check["steps"], check["agent_steps"], check["unit"]) == (100, 50, "simulator steps")
    assert suite.check_target(swingup, runs)["result"] == "not measured"
    table = suite.targets_table([check])
    row = (
        "| DMCPendulumSwingup-v0 | 100 simulator steps | eval return >= 750 (mean over seeds) | 755.0 (per seed 700.0, 810.0)"
    )
    assert row + " | met |" in table
    assert "| not run |" in suite.targets_table([suite.check_target(swingup, [])])


def _episode_record(env_id, seed, algo, success_rates=(), train_returns=(0.0,) * 10):
    """A record with evaluations ``(episode, success rate)`` and the training returns."""
    evals = [{"step": 0, "episode": e, "success_rate": r, "mean_return": 0.0, "returns": [0.0]} for e, r in success_rates]
    return {"algo": algo, "env": env_id, "seed": seed, "evals": evals, "train_returns": list(train_returns),
            "wall_clock_s": 1.0}  # fmt: skip


def test_episode_targets(suite):
    pendulum, grid = suite.EPISODE_TARGETS
    env = pendulum.env_id
    pip = [_episode_record(env, k, "pip", [(40, 0.5), (e, 0.9), (e + 10, 1.0)]) for k, e in enumerate((50, 120, 50))]
    sac = [_episode_record(env, 0, "sac", [(200, 0.9)], [0.0] * 250), _episode_record(env, 1, "sac", [], [0.0] * 250)]
    check = suite.check_episode_target(pendulum, pip + sac)
    assert check["per_seed"] == [50, 120, 50] and check["mean"] == pytest.approx(73.33, abs=0.01)
    assert check["rival_per_seed"] == [200, None] and check["rival_mean"] == 225  # never: at its last episode, 250
    assert check["result"] == "met"
    assert suite.check_episode_target(pendulum, pip)["result"] == "not measured"  # no rival
    slow = [_episode_record(env, k, "pip", [(e, 0.95)]) for k, e in enumerate((100, 250, 200))]
    assert suite.check_episode_target(pendulum, slow + sac)["result"] == "missed"  # mean 183 > 150
    never = [*pip[:2], _episode_record(env, 2, "pip", [(250, 0.8)])]
    check = suite.check_episode_target(pendulum, never + sac)
    assert check["result"] == "missed" and check["mean"] is None and check["per_seed"] == [50, 120, None]
    fast_rival = [_episode_record(env, 0, "sac", [(60, 1.0)])]
    assert suite.check_episode_target(pendulum, pip + fast_rival)["result"] == "missed"  # not sooner than SAC

    # the grid world: the first 50-episode window of training returns at 12; the limit scales as the budgets
    returns = [0.0] * 100 + [12.0] * 60
    runs = [_episode_record(grid.env_id, 0, "pip", train_returns=returns)]
    runs.append(_episode_record(grid.env_id, 0, "sac", train_returns=[0.0] * 400))
    check = suite.check_episode_target(grid, runs)
    assert check["per_seed"] == [150] and check["rival_mean"] == 400 and check["result"] == "met"
    assert suite.check_episode_target(grid, runs, steps_scale=0.25)["result"] == "missed"  # limit 100 episodes
    table = suite.targets_table([check])
    assert "| ContinuousGridWorld-v0 | 400 episodes | training return (mean of 50 episodes) >= 12 within 400" in table
    assert "episodes 150 (mean 150); sac never (mean 400, never counted at the last episode) | met |" in table


def test_summary_rows(suite):
    records = [
        _record("DMCPendulumSwingup-v0", k, [(50_000, [0.0]), (100_000, [v])], wall=100.0 + k, eval_wall=50.0)
        for k, v in enumerate((100.0, 300.0, 500.0))
    ]
    records.append(_record("DMCPendulumSwingup-v0", 0, [(100_000, [42.0])], algo="sac"))
    rows = suite.summarize(records, "DMCPendulumSwingup-v0", ["pip", "td3", "sac"])
    assert [row["algo"] for row in rows] == ["pip", "sac"]
    pip = rows[0]
    assert pip["final_return"] == [100.0, 300.0, 500.0] and pip["final_return_mean"] == 300.0
    assert pip["final_return_std"] == pytest.approx(np.std([100, 300, 500]))
    assert pip["final_return_iqm"] == 300.0 and pip["final_return_ci"][0] <= 300.0 <= pip["final_return_ci"][1]
    # agent steps 50,000 and 100,000 are simulator steps 100,000 and 200,000
    assert pip["return_at_step"] == {"100000": 0.0, "200000": 300.0}
    assert rows[1]["return_at_step"] == {"100000": None, "200000": 42.0}
    assert pip["wall_clock_s_mean"] == 101.0 and pip["train_s_per_1000_steps_mean"] == pytest.approx(0.51)
    table = suite.task_table(rows, [], "DMCPendulumSwingup-v0", 1.0, not_run=["td3"])
    assert "| pip | 3 | 300.0 +- 163.3 |" in table and "eval return at 100,000 simulator steps" in table
    assert "| td3 | - | not run | not run | not run | not run | - | - |" in table
    assert "training s per 1,000 agent steps" in table


# --- the published anchors ------------------------------------------------------------------------------------------


def test_the_anchors_load(suite):
    anchors = suite.load_anchors()
    with open(suite.ANCHORS_FILE, encoding="utf-8", newline="") as file:
        rows = list(csv.DictReader(file))
    assert set(rows[0]) == {"source", "algo", "task", "env_step", "seed", "value"}
    assert {a["env"] for a in anchors} >= set(suite.DMC_TASKS)
    assert {a["algorithm"] for a in anchors} == set(suite.ANCHOR_LABELS)
    assert {a["step"] for a in anchors} == set(suite.ANCHOR_STEPS) and all(a["source"] for a in anchors)
    # the means over seeds are the file's own mean rows
    means = {(r["task"], r["algo"], int(r["env_step"])): float(r["value"]) for r in rows if r["seed"].startswith("mean")}
    published = {v: k for k, v in suite.ANCHOR_TASKS.items()}
    checked = 0
    for env_id in suite.DMC_TASKS:
        for ref in suite.references(anchors, env_id):
            for step in suite.ANCHOR_STEPS:
                value = ref["mean_at_step"][str(step)]
                if value is not None:
                    assert value == pytest.approx(means[published[env_id], ref["algorithm"], step], abs=0.051)
                    checked += 1
    assert checked > 80
    refs = {r["algorithm"]: r for r in suite.references(anchors, "DMCPendulumSwingup-v0")}
    assert list(refs) == list(suite.ANCHOR_LABELS)  # every published agent has pendulum-swingup
    assert refs["tdmpc2"]["seeds"] == 3 and refs["mrq"]["seeds"] == refs["bro(RR10)"]["seeds"] == 10
    assert (
        round(refs["tdmpc2"]["mean_at_step"]["100000"], 1) == 724.0
        and round(refs["bro(RR10)"]["mean_at_step"]["100000"], 1) == 811.9
    )
    assert suite.references(anchors, "Pendulum-v1") == []
    assert suite.ANCHOR_TASKS["dmc:cup-catch"] == "DMCBallInCupCatch-v0"
    assert suite.ANCHOR_TASKS["dmc:finger-turn-hard"] == "DMCFingerTurnHard-v0"
    walker = {r["algorithm"]: r for r in suite.references(anchors, "DMCWalkerWalk-v0")}
    assert walker["dreamerv3"]["seeds_at_step"] == {"100000": 3, "200000": 2}  # one seed has no 200k row
    assert "802.3 (2 seeds)" in suite.task_table([], [walker["dreamerv3"]], "DMCWalkerWalk-v0", 1.0)


def test_the_committed_dmc_records_read_in_simulator_steps(suite):
    """The suite's DeepMind Control runs (100,000 agent steps, evaluated every 10,000) read at 100k and 200k
    simulator steps, their evaluations at 50,000 and 100,000 agent steps."""
    folder = SCRIPT.parents[1] / "docs" / "data" / "task_suite" / "suite"
    records = [json.loads(path.read_text()) for path in sorted(folder.glob("pip__DMC*.json"))]
    assert len(records) >= 6 and {r["action_repeat"] for r in records} == {2}
    budgets = {r["env"]: (r["steps"], r["simulator_steps"]) for r in records}
    assert budgets["DMCPendulumSwingup-v0"] == budgets["DMCCartpoleSwingupSparse-v0"] == (100_000, 200_000)
    assert all(budgets[env] == (50_000, 100_000) for env in suite.DMC_TASKS[2:] if env in budgets)
    assert all(r["conf_file"] is None for r in records)  # the library's defaults, one configuration
    pendulum, cartpole = (suite.summarize(records, env_id, ["pip"])[0] for env_id in suite.DMC_TASKS[:2])
    assert {k: round(v, 1) for k, v in pendulum["return_at_step"].items()} == {"100000": 668.9, "200000": 745.7}
    assert {k: round(v, 1) for k, v in cartpole["return_at_step"].items()} == {"100000": 85.9, "200000": 445.0}
    check = suite.check_target(suite.TARGETS[2], records)
    assert check["steps"] == 200_000 and check["agent_steps"] == 100_000 and check["result"] == "missed"


def test_the_per_task_trial_keeps_the_settings_pip_yml_had(suite):
    """The per-task settings that left zoo_configs/pip.yml: their file configures the same three tasks, and the runs
    made with them name it (and the file they were made with)."""
    conf = SCRIPT.parents[1] / "benchmarks" / "configs" / "pip_per_task.yml"
    sections = yaml.safe_load(conf.read_text())
    assert sections["MountainCarContinuous-v0"]["intrinsic_reward"] == 1.0
    assert sections["DMCPendulumSwingup-v0"]["intrinsic_reward"] == 0.1
    assert sections["DMCCartpoleSwingupSparse-v0"]["n_steps"] == 3
    config, name = suite.algo_config("pip", "DMCCartpoleSwingupSparse-v0", str(conf))
    assert name == config.conf_file == str(conf)
    name = "benchmarks/configs/pip_per_task.yml"  # as the command gives it, from the repository's root
    folder = SCRIPT.parents[1] / "docs" / "data" / "task_suite" / "trials" / "per_task"
    records = [json.loads(path.read_text()) for path in sorted(folder.glob("pip__*.json"))]
    assert len(records) == 9 and {r["env"] for r in records} == set(sections)
    assert {(r["conf_file"], r["made_with_conf_file"]) for r in records} == {(name, "zoo_configs/pip.yml")}


def test_threads_and_keep_models_reach_every_run(suite, tmp_path):
    argv = ["--tasks", "Pendulum-v1", "--algos", "pip", "crossq", "--out", str(tmp_path)]
    plain, _ = suite.build_specs(suite._parser().parse_args(argv))
    asked, _ = suite.build_specs(suite._parser().parse_args([*argv, "--threads", "2", "--keep-models"]))
    assert {(s.threads, s.keep_model) for s in plain} == {(1, False)}
    assert {(s.threads, s.keep_model) for s in asked} == {(2, True)}
    assert [s.identity() for s in asked] == [s.identity() for s in plain]
    with pytest.raises(SystemExit):
        suite._parser().parse_args([*argv, "--threads", "0"])
