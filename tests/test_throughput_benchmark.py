"""The training-throughput benchmark (benchmarks/throughput.py) on tiny settings: what its JSON holds."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


# The benchmark with its models made tiny: each model the benchmark builds gets a short random warm-up, and PIP a swarm
# of 4 particles, one iteration and plans of 2 steps; torch's default is one thread (OMP_NUM_THREADS=1), since the
# thread trap's case with torch's default threads beside its busy process is the slowdown it measures (minutes here).
# Its records are checked, not its speed; torch's setting given back is tested in tests/test_threads.py.
TINY = """
import sys
sys.path.insert(0, sys.argv[1])
import throughput

def tiny_build(algo, task, seed=0, pip_conf=None, **hyperparams):
    import gymnasium as gym
    import sparse_envs  # noqa: F401
    from sb3_pip.experiments.specs import AlgoConfig
    from sb3_pip.experiments.training import build_model

    planner = dict(n_particles=4, n_iterations=1, plan_length=2, n_neighbors=2)
    policy_kwargs = dict(planner_kwargs=planner) if algo == "pip" else {}
    hyperparams = {"learning_starts": 20, **hyperparams}
    config = AlgoConfig(algo, throughput.section_or_defaults(algo, task, pip_conf), hyperparams, policy_kwargs)
    return build_model(config, task, gym.make(task), seed)

throughput.build = tiny_build
sys.argv = ["benchmarks/throughput.py", *sys.argv[2:]]
throughput.main()
"""


def run(tmp_path: Path, *arguments: str, tiny: bool = False) -> dict:
    out = tmp_path / "throughput.json"
    script = ["-c", TINY, str(ROOT / "benchmarks")] if tiny else [str(ROOT / "benchmarks" / "throughput.py")]
    command = [sys.executable, *script, *arguments, "--out", str(out)]
    # no wall-clock limit of its own: a tiny budget, and pytest-timeout for a hang (a busy machine only makes it slower)
    env = {**os.environ, "OMP_NUM_THREADS": "1"} if tiny else None
    subprocess.run(command, check=True, cwd=ROOT, capture_output=True, env=env)
    return json.loads(out.read_text())


@pytest.mark.slow
def test_throughput_and_thread_trap_records(tmp_path: Path) -> None:
    result = run(
        tmp_path,
        *("--parts", "throughput", "trap", "--tasks", "ContinuousGridWorld-v0", "--algos", "pip", "sac"),
        *("--steps", "45", "--trap-task", "ContinuousGridWorld-v0", "--trap-steps", "30"),
        tiny=True,
    )
    pip, sac = result["throughput"]
    assert (pip["algo"], sac["algo"]) == ("pip", "sac") and pip["config"] == sac["config"] == "zoo_configs"
    assert pip["steps"] == sac["steps"] == 45 and pip["trained_steps_per_s"] > 0 and sac["trained_steps_per_s"] > 0
    assert {"planning", "critic", "reward_model", "rest"} <= set(pip["phases_s"])
    ratio = result["ratios_trained_steps_per_s"]["ContinuousGridWorld-v0 pip/sac"]
    assert abs(ratio - pip["trained_steps_per_s"] / sac["trained_steps_per_s"]) < 0.02 * ratio + 0.01
    trap = result["thread_trap"]
    assert [(r["beside"], r["case"]) for r in trap] == [
        (beside, case)
        for beside in ("nothing", "busy_process")
        for case in ("pip_as_written", "torch_default_threads", "global_one_thread")
    ]
    default = result["machine"]["torch_default_threads"]
    # PIP gives torch's setting back after learn() and predict(), whatever the case set
    assert [r["torch_threads_after"] for r in trap] == [default, default, 1] * 2
    assert all(r["train_ratio_to_one_thread"] > 0 for r in trap)


def test_pip_conf_chooses_the_file_of_pip_s_sections() -> None:
    """``--pip-conf``: PIP takes its section of that file where it has one, the library's defaults elsewhere, and the
    record names the file; the other algorithms keep their bundled files."""
    spec = importlib.util.spec_from_file_location("throughput", ROOT / "benchmarks" / "throughput.py")
    throughput = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(throughput)
    trial = str(ROOT / "benchmarks" / "configs" / "pip_per_task.yml")
    assert throughput.section_or_defaults("pip", "MountainCarContinuous-v0") is None  # one configuration: defaults
    assert throughput.section_or_defaults("pip", "MountainCarContinuous-v0", trial) == trial
    assert throughput.section_or_defaults("pip", "Pendulum-v1", trial) is None
    assert throughput.section_or_defaults("sac", "SparsePendulum-v0", trial) == str(ROOT / "zoo_configs" / "sac.yml")
    assert throughput.config_name(trial) == trial and throughput.config_name(None) == "defaults"
    assert throughput.config_name(throughput.section_or_defaults("pip", "SparsePendulum-v0")) == "zoo_configs"


@pytest.mark.slow
def test_the_paper_scale_grid_run_reports_its_wall_clock(tmp_path: Path) -> None:
    grid = run(tmp_path, "--parts", "paper_grid", "--grid-envs", "2", "--grid-episodes", "6")["paper_grid"]
    assert grid["n_envs"] == 2 and grid["episodes"] >= 6 and grid["steps"] > 0 and grid["minutes"] >= 0
    assert grid["eval_episodes"] == 100 and 0.0 <= grid["final_eval_success_rate"] <= 1.0


def test_the_busy_process_ends_when_the_benchmark_is_killed(tmp_path: Path) -> None:
    """A benchmark killed (``kill -9``, a test's timeout) mid-measurement leaves no busy loop spinning on a core."""
    import os
    import signal
    import time

    script = (
        "import sys, time\n"
        f"sys.path.insert(0, {str(ROOT / 'benchmarks')!r})\n"
        "from throughput import start_busy_process\n"
        "print(start_busy_process().pid, flush=True)\n"
        "time.sleep(60)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    busy_pid = int(parent.stdout.readline())
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            os.kill(busy_pid, 0)
        except ProcessLookupError:
            return
        with open(f"/proc/{busy_pid}/stat") as stat:
            if stat.read().split()[2] == "Z":  # ended, waiting to be reaped
                return
        time.sleep(0.1)
    os.kill(busy_pid, signal.SIGKILL)
    pytest.fail("the busy process outlived the benchmark that started it")


def test_the_rollout_part_times_the_step_by_step_loop_on_its_own_model_only() -> None:
    spec = importlib.util.spec_from_file_location("throughput", ROOT / "benchmarks" / "throughput.py")
    throughput = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(throughput)
    from sb3_pip import PIP

    model, other = (PIP("SparsePendulum-v0", dynamics_model="learned", learning_starts=50, seed=0) for _ in range(2))
    model.learn(60)
    fused = [module for module in model.policy.modules() if callable(getattr(module, "rollout", None))]
    assert fused  # the learned dynamics model
    calls = []
    for module in fused:
        module.register_forward_hook(lambda *_: calls.append(1))
    obs = model.env.reset()

    def forward_calls_of_one_decision() -> int:
        calls.clear()
        model.predict(obs)
        return len(calls)

    assert forward_calls_of_one_decision() == 0  # the fused rollout calls no forward
    with throughput.step_by_step_rollouts(model.policy):
        assert forward_calls_of_one_decision() > 0  # one forward per plan step
        # another model keeps its fused rollout
        assert len([module for module in other.policy.modules() if callable(getattr(module, "rollout", None))]) == len(fused)
    assert forward_calls_of_one_decision() == 0 and all("rollout" not in vars(module) for module in fused)
