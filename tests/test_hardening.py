"""
The model side of hardening: saves that a kill cannot truncate, dynamics files that cannot run code, non-finite
values caught where they enter, what ``predict(deterministic=True)`` returns, clear errors for wrong files and
arguments.
"""

from __future__ import annotations

import io
import os
import pickle
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_pip import CACLA, PIP
from tests.algorithms import ALGOS, GRID, observations, quick_model
from tests.space_envs import Poisoned

ROOT = Path(__file__).resolve().parents[1]

# --- saves a kill cannot truncate ------------------------------------------------------------------------------------

#: a child process saves once, says so, then saves again through a writer that stops halfway (half the bytes written)
#: and waits there to be killed
_SLOW_SAVE_CHILD = textwrap.dedent(
    """
    import io, pickle, sys, time
    from pathlib import Path
    import torch as th
    import stable_baselines3.common.save_util as save_util
    from sb3_pip import CACLA, PIP
    from tests.algorithms import quick_model

    what, path, marker = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    model = quick_model(PIP if what in ("dynamics", "model") else CACLA, learning_starts=0 if what != "dynamics" else 40,
                        **({"dynamics_model": "learned", "dynamics_kwargs": {"epochs": 1}} if what == "dynamics" else {}))
    model.learn(60)
    save = {
        "model": lambda: model.save(path),
        "replay_buffer": lambda: model.save_replay_buffer(path),
        "dynamics": lambda: model.save_dynamics(path),
        "policy": lambda: model.policy.save(path),
    }[what]
    save()
    print("saved", flush=True)
    real_th_save, real_dump = th.save, pickle.dump

    def stop_halfway(data: bytes, file) -> None:
        file.write(data[: len(data) // 2])
        file.flush()
        marker.touch()
        time.sleep(600)

    def slow_th_save(obj, file, *args, **kwargs):
        buffer = io.BytesIO()
        real_th_save(obj, buffer, *args, **kwargs)
        if isinstance(file, (str, Path)):
            file = open(file, "wb")
        stop_halfway(buffer.getvalue(), file)

    def slow_dump(obj, file, *args, **kwargs):
        stop_halfway(pickle.dumps(obj, *args, **kwargs), file)

    th.save = slow_th_save
    save_util.th.save = slow_th_save
    save_util.pickle.dump = slow_dump
    save()
    """
)

SAVES = {
    "model": ("pip.zip", lambda path: PIP.load(path)),
    "replay_buffer": ("buffer.pkl", lambda path: quick_model(CACLA).load_replay_buffer(path)),
    "dynamics": ("dynamics.pt", lambda path: __import__("sb3_pip").common.dynamics.load_dynamics(path)),
    "policy": ("policy.pth", lambda path: __import__("sb3_pip").CACLAPolicy.load(path)),
}


@pytest.mark.parametrize("what", sorted(SAVES))
@pytest.mark.slow
def test_a_kill_during_a_save_keeps_the_previous_file(tmp_path, what):
    name, load = SAVES[what]
    path, marker = tmp_path / name, tmp_path / "halfway"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    child = subprocess.Popen(
        [sys.executable, "-c", _SLOW_SAVE_CHILD, what, str(path), str(marker)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "saved", child.stderr.read()  # type: ignore[union-attr]
        saved = path.read_bytes()
        deadline = time.monotonic() + 120
        while not marker.exists():
            assert child.poll() is None, child.stderr.read()  # type: ignore[union-attr]
            assert time.monotonic() < deadline, "the second save never got halfway"
            time.sleep(0.05)
        os.kill(child.pid, signal.SIGKILL)  # halfway through the second save
        child.wait(30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(30)
    assert path.read_bytes() == saved  # the previous copy, whole
    load(path)


def test_a_new_save_removes_the_temporary_file_of_a_killed_one(tmp_path):
    model = quick_model(CACLA)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f"model.zip.tmp-{socket.gethostname()}-{dead.pid}"
    stale.write_bytes(b"half a model")
    live = tmp_path / f"model.zip.tmp-{socket.gethostname()}-{os.getppid()}"  # a live process's save in progress
    live.write_bytes(b"in progress")
    model.save(tmp_path / "model")  # ".zip" added, as SB3 does
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["model.zip", live.name])
    CACLA.load(tmp_path / "model.zip")


def test_saves_keep_sb3s_path_rules(tmp_path):
    model = quick_model(CACLA)
    model.learn(40)
    model.save(tmp_path / "new" / "folder" / "model")  # missing folders are created, ".zip" added
    model.save_replay_buffer(tmp_path / "buffer")  # ".pkl" added
    model.save(tmp_path / "model.v1")  # a name with a suffix stays as it is
    assert {p.name for p in tmp_path.rglob("*") if p.is_file()} == {"model.zip", "buffer.pkl", "model.v1"}
    file = io.BytesIO()
    model.save(file)  # file-like objects are written as they are
    file.seek(0)
    CACLA.load(file)
    assert list(tmp_path.rglob("*.tmp-*")) == []


def test_saving_where_no_file_can_be_written_names_the_path(tmp_path):
    model = quick_model(CACLA)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    for save in (model.save, model.save_replay_buffer, model.policy.save):
        with pytest.raises(OSError, match="a_file"):
            save(blocker / "model.zip")
    pip = quick_model(PIP, dynamics_model="learned", learning_starts=40, dynamics_kwargs=dict(epochs=1))
    with pytest.raises(OSError, match=r"Cannot save the dynamics model to .*a_file"):
        pip.save_dynamics(blocker / "dynamics.pt")


def test_saving_into_a_read_only_folder_names_the_path(tmp_path, monkeypatch):
    import sb3_pip.utils.files as files

    model = quick_model(CACLA)

    def refuse(path, *args, **kwargs):
        raise PermissionError(13, "Permission denied", os.fspath(path))

    monkeypatch.setattr(files.os, "open", refuse)  # as a read-only folder does, for users other than root
    with pytest.raises(PermissionError, match=r"Cannot save the model to .*read_only.*Permission denied"):
        model.save(tmp_path / "read_only" / "model.zip")


# --- dynamics files that cannot run code ------------------------------------------------------------------------------


class _WritesAMarker:
    """Unpickling this runs ``touch <marker>``: what a crafted file can do to an unpickler that runs code."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _learned_pip(**kwargs):
    return quick_model(PIP, dynamics_model="learned", learning_starts=40, dynamics_kwargs=dict(epochs=1), **kwargs)


def test_a_crafted_dynamics_file_runs_no_code(tmp_path):
    from sb3_pip.common.dynamics import load_dynamics

    marker, path = tmp_path / "code_ran", tmp_path / "crafted.pt"
    th.save({"kind": "learned", "kwargs": _WritesAMarker(marker), "state_dict": {}}, path)
    with pytest.raises(ValueError, match=r"crafted.pt.* names posix.system.*convert_dynamics_file"):
        load_dynamics(path)
    with pytest.raises(ValueError, match=r"crafted.pt.*allow_pickle=True"):
        quick_model(PIP, dynamics_model=str(path))
    assert not marker.exists()


def test_dynamics_files_are_plain_data_and_round_trip(tmp_path):
    from sb3_pip.common.dynamics import EnsembleDynamics, LearnedDynamics, load_dynamics

    pip = _learned_pip()
    pip.learn(50)
    path = tmp_path / "dynamics.pt"
    pip.save_dynamics(path)
    data = th.load(path, weights_only=True)  # no class, no function: weights_only reads it
    assert data["format"] == "sb3_pip.dynamics" and data["kwargs"]["activation_fn"] == "ReLU"
    assert set(data["kwargs"]["observation_space"]) == {"low", "high", "shape", "dtype"}
    loaded = load_dynamics(path)
    assert isinstance(loaded, LearnedDynamics) and loaded.observation_space == pip.observation_space
    obs, act = th.rand(4, 2), th.rand(4, 2) * 0.2 - 0.1
    th.testing.assert_close(loaded(obs, act), pip.policy.dynamics(obs, act))
    ensemble = EnsembleDynamics(pip.observation_space, pip.action_space, n_members=2, net_arch=[8], activation_fn=th.nn.Tanh)
    ensemble.save(tmp_path / "ensemble.pt")
    again = load_dynamics(tmp_path / "ensemble.pt")
    assert again.activation_fn is th.nn.Tanh and again.n_members == 2
    th.testing.assert_close(again(obs, act), ensemble(obs, act))


def test_a_dynamics_file_of_the_pickled_format_converts_on_request(tmp_path):
    from sb3_pip.common.dynamics import LearnedDynamics, convert_dynamics_file, load_dynamics

    pip = _learned_pip()
    model = pip.policy.dynamics
    old = tmp_path / "old.pt"  # the format of earlier releases: pickled spaces and activation class
    th.save({"kind": "learned", "kwargs": model.constructor_kwargs(), "state_dict": model.state_dict()}, old)
    with pytest.raises(ValueError, match=r"earlier sb3-pip.*convert_dynamics_file"):
        load_dynamics(old)
    with pytest.warns(UserWarning, match="runs any code"):
        assert isinstance(load_dynamics(old, allow_pickle=True), LearnedDynamics)
    with pytest.warns(UserWarning, match="runs any code"):
        convert_dynamics_file(old)
    obs, act = th.rand(3, 2), th.zeros(3, 2)
    th.testing.assert_close(load_dynamics(old)(obs, act), model(obs, act))  # converted in place


def test_a_custom_activation_is_refused_when_saving_a_dynamics_file(tmp_path):
    from sb3_pip.common.dynamics import LearnedDynamics

    class Square(th.nn.Module):
        def forward(self, x):
            return x * x

    pip = _learned_pip()
    model = LearnedDynamics(pip.observation_space, pip.action_space, activation_fn=Square)
    with pytest.raises(ValueError, match=r"activation_fn=.*Square.*model.save"):
        model.save(tmp_path / "dynamics.pt")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "content, match",
    [
        (lambda path, pip: th.save(th.zeros(3), path), "holds a Tensor"),
        (lambda path, pip: th.save({"state_dict": {}, "data": {}}, path), "lacks kwargs"),  # a policy file's layout
        (lambda path, pip: pip.save(path), "not a dynamics model file"),  # a whole model's zip
        (lambda path, pip: path.write_text("text"), "not a dynamics model file"),
        (lambda path, pip: path.write_bytes(b""), "not a dynamics model file"),
        (
            lambda path, pip: th.save(
                {"format": "sb3_pip.dynamics", "version": 2, "kind": "learned", "kwargs": {}, "state_dict": {}}, path
            ),
            "lacks the model's observation_space",
        ),
        (
            lambda path, pip: th.save({"format": "sb3_pip.dynamics", "kind": "other", "kwargs": {}, "state_dict": {}}, path),
            "kind 'other'|observation_space",
        ),
    ],
)
def test_load_dynamics_on_a_wrong_file_says_what_it_expected(tmp_path, content, match):
    from sb3_pip.common.dynamics import load_dynamics

    pip = quick_model(PIP)
    path = tmp_path / "wrong.pt"
    content(path, pip)
    with pytest.raises(ValueError, match=match) as error:
        load_dynamics(path)
    assert "wrong.pt" in str(error.value)


def test_load_dynamics_on_a_file_of_other_weights_names_it(tmp_path):
    from sb3_pip.common.dynamics import load_dynamics

    pip = _learned_pip()
    path = tmp_path / "dynamics.pt"
    pip.save_dynamics(path)
    data = th.load(path, weights_only=True)
    data["kwargs"]["net_arch"] = [3]
    th.save(data, path)
    with pytest.raises(ValueError, match=r"weights in '.*dynamics.pt' do not fit"):
        load_dynamics(path)


# --- non-finite values ------------------------------------------------------------------------------------------------


def _poisoned_model(model_class, what, value=float("nan"), **kwargs):
    env = Poisoned(gym.make(GRID), what, value)
    return quick_model(model_class, env, **kwargs)


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("what, value", [("reward", float("nan")), ("reward", float("inf")), ("observation", float("nan"))])
def test_a_non_finite_transition_is_refused_by_name(model_class, what, value):
    model = _poisoned_model(model_class, what, value)
    with pytest.raises(ValueError, match=rf"non-finite (next )?{what} \({value}\) from env 0 at step 20.*skip_non_finite"):
        model.learn(60)
    size = model.replay_buffer.size()
    assert size == 19 and np.isfinite(model.replay_buffer.rewards[:size]).all()


class _Capture(KVWriter):
    def __init__(self) -> None:
        self.rows: list[dict] = []

    def write(self, key_values, key_excluded, step=0) -> None:
        self.rows.append(dict(key_values))


@pytest.mark.parametrize("model_class", ALGOS)
def test_skip_non_finite_leaves_the_step_out_warns_and_counts(model_class):
    model = _poisoned_model(model_class, "reward", float("inf"), skip_non_finite=True)
    capture = _Capture()
    model.set_logger(Logger(None, [capture]))
    with pytest.warns(RuntimeWarning, match=r"left 1 transition\(s\) with non-finite values out.*reward \(inf\)"):
        model.learn(60, log_interval=1)
    size = model.replay_buffer.size()
    assert size == 59 and np.isfinite(model.replay_buffer.rewards[:size]).all()
    assert model.non_finite_skipped == 1
    assert capture.rows and capture.rows[-1]["rollout/non_finite_skipped"] == 1
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


@pytest.mark.parametrize("model_class", ALGOS)
def test_skip_non_finite_with_several_envs_leaves_out_the_step_of_each(model_class):
    env = make_vec_env(lambda: Poisoned(gym.make(GRID), "observation"), n_envs=2, vec_env_cls=DummyVecEnv)
    model = quick_model(model_class, env, skip_non_finite=True)  # from the NaN observation each env acts at random
    with pytest.warns(RuntimeWarning, match="next observation"):
        model.learn(60)
    assert model.non_finite_skipped == 4  # both envs poisoned at step 20, then their NaN start of step 21
    assert np.isfinite(model.replay_buffer.observations[: model.replay_buffer.size()]).all()


def test_a_huge_reward_stops_the_critic_before_its_weights_turn_nan():
    model = _poisoned_model(CACLA, "reward", 1e30)
    with pytest.raises(ValueError, match="critic's TD\\(0\\) loss is inf"):
        model.learn(100)
    assert all(th.isfinite(p).all() for p in model.policy.critic.parameters())


class _NaNDynamics(th.nn.Module):
    def forward(self, obs, action):
        return obs * float("nan")


def test_a_non_finite_dynamics_module_is_refused_when_pip_is_built():
    with pytest.raises(ValueError, match="_NaNDynamics returned non-finite next observations"):
        quick_model(PIP, dynamics_model=_NaNDynamics())


@pytest.mark.parametrize(
    "poison, match", [("dynamics", r"dynamics model \(LearnedDynamics\) predicts NaN"), ("critic", r"critic V\(s\)")]
)
def test_a_plan_with_no_finite_score_names_the_model_that_gave_it(poison, match):
    model = _learned_pip()
    model.learn(50)
    network = model.policy.dynamics if poison == "dynamics" else model.policy.critic
    with th.no_grad():
        next(network.parameters()).fill_(float("nan"))
    for deterministic in (True, False):
        with pytest.raises(ValueError, match=rf"cannot plan for observation row\(s\) \[0, 1\]: .*{match}"):
            model.predict(observations(GRID, 2), deterministic=deterministic)


@pytest.mark.parametrize("model_class", ALGOS)
def test_a_non_finite_observation_given_to_predict_is_named(model_class):
    model = quick_model(model_class)
    obs = observations(GRID, 2)
    obs[1, 0] = np.nan
    with pytest.raises(
        ValueError, match=rf"{model_class.__name__} got non-finite observations \(NaN or inf\) in row\(s\) \[1\]"
    ):
        model.predict(obs, deterministic=True)


def test_the_dynamics_trainer_refuses_non_finite_data():
    from sb3_pip.common.dynamics import DynamicsTrainer, LearnedDynamics

    pip = quick_model(PIP)
    model = LearnedDynamics(pip.observation_space, pip.action_space, net_arch=[8])
    trainer = DynamicsTrainer(model, epochs=1, batch_size=8)
    obs, action = th.rand(20, 2), th.zeros(20, 2)
    next_obs = obs.clone()
    next_obs[7, 1] = float("inf")
    for fit in (trainer.fit, lambda *data: trainer.fit_early_stopping(*data, max_steps=5)):
        with pytest.raises(ValueError, match="non-finite next observations \\(row 7 of 20"):
            fit(obs, action, next_obs)
    assert all(th.isfinite(p).all() for p in model.parameters())


# --- what predict(deterministic=True) returns -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained_pip():
    model = quick_model(PIP)
    model.learn(150)
    return model


@pytest.mark.parametrize("model_class", ALGOS)
def test_deterministic_predict_is_a_function_of_each_row(model_class, trained_pip):
    model = trained_pip if model_class is PIP else quick_model(CACLA)
    obs = observations(GRID, 6)
    actions = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], actions)  # the same, however often
    one_by_one = np.concatenate([model.predict(row, deterministic=True)[0][None] for row in obs])
    np.testing.assert_allclose(one_by_one, actions, rtol=0, atol=1e-6)  # a batch gives each row's own action
    others = observations(GRID, 9)[6:]  # row 2 among other rows, at another place
    mixed = model.predict(np.concatenate([others[:1], obs[2:3], others[1:]]), deterministic=True)[0]
    np.testing.assert_allclose(mixed[1], actions[2], rtol=0, atol=1e-6)


def test_episode_start_keeps_the_warm_start_memory_like_a_recurrent_state(trained_pip):
    model = trained_pip
    obs = observations(GRID, 3)
    start, going_on = np.ones(3, dtype=bool), np.zeros(3, dtype=bool)

    def episode() -> list[np.ndarray]:
        return [
            model.predict(obs + 0.01 * k, episode_start=start if k == 0 else going_on, deterministic=True)[0] for k in range(4)
        ]

    first = episode()
    np.testing.assert_array_equal(np.stack(episode()), np.stack(first))  # episode_start=True rows start afresh
    assert model.policy.eval_planner.warm_plan is not None  # the memory carried the plans from call to call
    fresh = np.stack([model.predict(obs + 0.01 * k, deterministic=True)[0] for k in range(4)])
    np.testing.assert_array_equal(fresh[0], first[0])  # a fresh memory: the pure function's action
    # without episode_start nothing is remembered: evaluation above is unchanged by these calls
    np.testing.assert_array_equal(np.stack(episode()), np.stack(first))


def test_evaluate_policy_is_repeatable(trained_pip):
    from stable_baselines3.common.evaluation import evaluate_policy

    results = []
    for _ in range(2):
        env = make_vec_env(GRID, n_envs=2, seed=5, vec_env_cls=DummyVecEnv)
        results.append(evaluate_policy(trained_pip, env, n_eval_episodes=4, deterministic=True, return_episode_rewards=True))
    assert results[0] == results[1]


def test_predict_on_an_empty_batch_says_so(trained_pip):
    with pytest.raises(ValueError, match=r"batch of observations .*got shape \(0, 2\)") as error:
        trained_pip.predict(np.zeros((0, 2), dtype=np.float32), deterministic=True)
    assert "batch_size" not in str(error.value)


# --- clear errors for wrong files -------------------------------------------------------------------------------------


def test_loading_another_algorithms_file_names_it(tmp_path):
    from stable_baselines3 import SAC

    SAC("MlpPolicy", "Pendulum-v1", buffer_size=100, policy_kwargs=dict(net_arch=[8])).save(tmp_path / "sac")
    quick_model(CACLA).save(tmp_path / "cacla.zip")
    quick_model(PIP).save(tmp_path / "pip.zip")
    with pytest.raises(ValueError, match=r"sac.zip' holds a model of another algorithm \(SAC.*PIP model"):
        PIP.load(tmp_path / "sac.zip")
    with pytest.raises(ValueError, match=r"another algorithm \(SAC"):
        PIP.load(tmp_path / "sac")  # SB3's rule: ".zip" tried after the name as given
    with pytest.raises(ValueError, match=r"another algorithm \(CACLA.*not a PIP model"):
        PIP.load(tmp_path / "cacla.zip")
    with pytest.raises(ValueError, match=r"another algorithm \(PIP.*not a CACLA model"):
        CACLA.load(tmp_path / "pip.zip")
    with open(tmp_path / "sac.zip", "rb") as file, pytest.raises(ValueError, match=r"another algorithm \(SAC"):
        CACLA.load(file)
    PIP.load(tmp_path / "pip.zip")


def test_a_truncated_replay_buffer_names_the_file(tmp_path):
    model = quick_model(CACLA)
    model.learn(50)
    model.save_replay_buffer(tmp_path / "replay_buffer.pkl")
    data = (tmp_path / "replay_buffer.pkl").read_bytes()
    other = quick_model(CACLA)
    kept = other.replay_buffer
    for fraction in (0.0, 0.01, 0.3, 0.6, 0.99):
        (tmp_path / "cut.pkl").write_bytes(data[: int(len(data) * fraction)])
        with pytest.raises(ValueError, match=r"Cannot load the replay buffer .*cut.pkl: the file is truncated"):
            other.load_replay_buffer(tmp_path / "cut.pkl")
        assert other.replay_buffer is kept
    (tmp_path / "not_a_buffer.pkl").write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(ValueError, match=r"not_a_buffer\.pkl holds a dict, not a replay buffer"):
        other.load_replay_buffer(tmp_path / "not_a_buffer.pkl")
    assert other.replay_buffer is kept


def test_gamma_out_of_range_is_named_with_a_reward_model():
    for gamma in (1.5, -0.1):
        with pytest.raises(ValueError, match=rf"^gamma must be a finite number in \[0, 1\], got {gamma}"):
            quick_model(PIP, reward_model=True, gamma=gamma)
    with pytest.raises(ValueError, match=r"^gamma must be .* got 0.0: with reward_model=True it is also the planner's"):
        quick_model(PIP, reward_model=True, gamma=0.0)


# --- SubprocVecEnv ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "model_class, kwargs",
    [
        (PIP, dict(dynamics_model="learned", learning_starts=20, dynamics_kwargs=dict(epochs=1))),
        (PIP, dict(dynamics_model="perfect")),
        (CACLA, {}),
    ],
)
def test_pip_and_cacla_train_on_a_subprocess_vec_env(model_class, kwargs):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # the grid world lacks optional attributes (e.g. observation_angle_pairs), which PIP and CACLA ask for
    env = make_vec_env(GRID, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv, vec_env_kwargs=dict(start_method="fork"))
    try:
        model = quick_model(model_class, env, **kwargs)
        model.learn(60)
        assert model.num_timesteps >= 60
        assert env.get_attr("spec")[0].id == GRID  # the workers are still there
    finally:
        env.close()


# --- every constructor argument checked -------------------------------------------------------------------------------

BAD_ARGUMENTS = [
    # both algorithms (the base class)
    ("both", dict(learning_rate=-1e-3), "learning_rate"),
    ("both", dict(learning_rate="fast"), "learning_rate"),
    ("both", dict(buffer_size=0), "buffer_size"),
    ("both", dict(buffer_size=10.5), "buffer_size"),
    ("both", dict(learning_starts=-1), "learning_starts"),
    ("both", dict(batch_size=0), "batch_size"),
    ("both", dict(tau=0.0), "tau"),
    ("both", dict(gamma=1.01), "gamma"),
    ("both", dict(gamma=float("nan")), "gamma"),
    ("both", dict(train_freq=0), "train_freq"),
    ("both", dict(train_freq=(1, "epoch")), "train_freq"),
    ("both", dict(train_freq="episode"), "train_freq"),
    ("both", dict(gradient_steps=-2), "gradient_steps"),
    ("both", dict(gradient_steps=1.5), "gradient_steps"),
    ("both", dict(target_update_interval=0), "target_update_interval"),
    ("both", dict(n_steps=0), "n_steps"),
    ("both", dict(optimize_memory_usage="yes"), "optimize_memory_usage"),
    ("both", dict(skip_non_finite=1), "skip_non_finite"),
    ("both", dict(replay_buffer_kwargs=[1]), "replay_buffer_kwargs"),
    ("both", dict(stats_window_size=0), "stats_window_size"),
    ("both", dict(seed=1.5), "seed"),
    ("both", dict(verbose=-1), "verbose"),
    ("both", dict(policy_kwargs=dict(activation_fn=th.nn.ReLU())), "activation_fn.*pass the class"),
    ("both", dict(policy_kwargs=dict(optimizer_class="adam")), "optimizer_class"),
    ("both", dict(policy_kwargs=dict(optimizer_kwargs=[0.9])), "optimizer_kwargs"),
    ("both", dict(policy_kwargs=dict(features_extractor_class=dict)), "features_extractor_class"),
    ("both", dict(policy_kwargs=dict(features_extractor_kwargs="rbf")), "features_extractor_kwargs"),
    ("both", dict(policy_kwargs=dict(net_arc=[8])), "policy_kwargs has 'net_arc', which .*Policy takes no .* net_arch,"),
    ("both", dict(device="tpu"), "`device` must be a torch.device or its name \\('auto', 'cpu'"),
    # PIP and its policy, planner and dynamics models
    (PIP, dict(dynamics_kwargs=[("net_arch", [8])]), "dynamics_kwargs"),
    (PIP, dict(dynamics_kwargs=dict(learning_rate=-1e-3)), "dynamics_kwargs learning_rate"),
    (PIP, dict(dynamics_kwargs=dict(epochs=0)), "dynamics_kwargs epochs"),
    (PIP, dict(dynamics_kwargs=dict(batch_size="256")), "dynamics_kwargs batch_size"),
    (PIP, dict(dynamics_kwargs=dict(validation_fraction=1.0)), "dynamics_kwargs validation_fraction"),
    (PIP, dict(dynamics_kwargs=dict(validation_fraction="0.1")), "dynamics_kwargs validation_fraction"),
    (PIP, dict(dynamics_kwargs=dict(train_freq=-1)), "dynamics_kwargs train_freq"),
    (PIP, dict(dynamics_kwargs=dict(train_freq=2.5)), "dynamics_kwargs train_freq"),
    (PIP, dict(dynamics_kwargs=dict(patience=0)), "dynamics_kwargs patience"),
    (PIP, dict(reward_model="yes"), "reward_model"),
    (PIP, dict(reward_model_kwargs="big"), "reward_model_kwargs"),
    (PIP, dict(reward_model=True, reward_model_kwargs=dict(width=3)), "reward_model_kwargs do not fit RewardModel"),
    (PIP, dict(reward_model=True, reward_model_kwargs=dict(net_arch=[0])), "reward_model_kwargs net_arch"),
    (PIP, dict(reward_model=True, reward_model_kwargs=dict(activation_fn=th.nn.Tanh())), "reward_model_kwargs activation_fn"),
    (PIP, dict(action_noise=0.1), "action_noise"),
    (PIP, dict(learning_starts="many"), "learning_starts"),
    (PIP, dict(policy_kwargs=dict(net_arch=[32, -1])), "net_arch"),
    (PIP, dict(policy_kwargs=dict(planner_kwargs=dict(n_particle=5))), "planner_kwargs do not fit PSOPlanner"),
    (PIP, dict(policy_kwargs=dict(planner_kwargs="fast")), "planner_kwargs"),
    (PIP, dict(policy_kwargs=dict(planner_kwargs=dict(pyswarms_compatible="no"))), "pyswarms_compatible"),
    (PIP, dict(policy_kwargs=dict(planner_seed=0.5)), "planner_seed"),
    (PIP, dict(policy_kwargs=dict(ensemble_aggregation="max")), "ensemble_aggregation"),
    (PIP, dict(policy_kwargs=dict(disagreement_penalty=-1)), "disagreement_penalty"),
    (PIP, dict(dynamics_model="learned", learning_starts=10, dynamics_kwargs=dict(net_arch=[8, 0])), "net_arch"),
    (PIP, dict(dynamics_model="learned", learning_starts=10, dynamics_kwargs=dict(activation_fn="relu")), "activation_fn"),
    (PIP, dict(dynamics_model="learned", learning_starts=10, dynamics_kwargs=dict(clip_to_observation_space=2)), "clip_to"),
    (PIP, dict(dynamics_model="ensemble", learning_starts=10, dynamics_kwargs=dict(n_members=0)), "n_members"),
    (PIP, dict(dynamics_model="ensemble", learning_starts=10, dynamics_kwargs=dict(net_arch=(8, 1.5))), "net_arch"),
    (PIP, dict(dynamics_model="learned", learning_starts=10, dynamics_kwargs=dict(angle_pairs=((0, 5),))), "angle_pairs"),
    (PIP, dict(dynamics_model=3), "dynamics_model"),
    # CACLA and its policy
    (CACLA, dict(use_variance="yes"), "use_variance"),
    (CACLA, dict(variance_beta=0.0), "variance_beta"),
    (CACLA, dict(max_variance_updates=0), "max_variance_updates"),
    (CACLA, dict(actor_learning_rate=-1.0), "actor_learning_rate"),
    (CACLA, dict(action_noise=-0.1), "action_noise"),
    (CACLA, dict(policy_kwargs=dict(net_arch=dict(pi=[8], q=[8]))), "net_arch"),
    (CACLA, dict(policy_kwargs=dict(actor_activation_fn=None)), "actor_activation_fn"),
]


@pytest.mark.parametrize(
    "model_class, kwargs, match",
    [(m, kwargs, match) for target, kwargs, match in BAD_ARGUMENTS for m in (ALGOS if target == "both" else (target,))],
)
def test_a_bad_constructor_argument_raises_a_value_error_naming_it(model_class, kwargs, match):
    with pytest.raises(ValueError, match=match):
        quick_model(model_class, **kwargs)


@pytest.mark.parametrize(
    "planner, kwargs, match",
    [
        ("pso", dict(n_particles=0), "n_particles"),
        ("pso", dict(c1=-1.0), "c1"),
        ("pso", dict(w=float("inf")), "w"),
        ("pso", dict(plan_length=0), "plan_length"),
        ("pso", dict(discount=0.0), "discount"),
        ("pso", dict(warm_start="yes"), "warm_start"),
        ("cem", dict(n_elites=100), "n_elites"),
        ("cem", dict(momentum=1.0), "momentum"),
        ("cem", dict(init_std=0.0), "init_std"),
        ("mppi", dict(temperature=0.0), "temperature"),
        ("mppi", dict(min_std=2.0, max_std=1.0), "max_std"),
    ],
)
def test_a_bad_planner_argument_raises_a_value_error_naming_it(planner, kwargs, match):
    from sb3_pip.common.planners import get_planner_class

    with pytest.raises(ValueError, match=match):
        get_planner_class(planner)(action_low=[-1.0], action_high=[1.0], **kwargs)


# --- spaces and budgets no SB3 default covers -------------------------------------------------------------------------


class _Endless(gym.Env):
    """A point in the plane moved by the action: no time limit and no terminal state, so an episode never ends."""

    def __init__(self, observation_space=None, action_space=None):
        self.observation_space = observation_space or gym.spaces.Box(-1.0, 1.0, (2,))
        self.action_space = action_space or gym.spaces.Box(-0.1, 0.1, (2,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = np.zeros(self.observation_space.shape, dtype=np.float32)
        return self.state.copy(), {}

    def step(self, action):
        self.state = np.clip(self.state + np.resize(action, self.state.shape), -1.0, 1.0).astype(np.float32)
        return self.state.copy(), -float(np.abs(self.state).sum()), False, False, {}


def _small(model_class, env, **kwargs):
    policy_kwargs = dict(
        net_arch=[8], **({"planner_kwargs": dict(n_particles=8, n_iterations=1, n_neighbors=4)} if model_class is PIP else {})
    )
    extra = dict(dynamics_kwargs=dict(epochs=1)) if model_class is PIP else {}
    return model_class(
        "MlpPolicy", env, learning_starts=20, batch_size=16, policy_kwargs=policy_kwargs, seed=0, **extra, **kwargs
    )


@pytest.mark.parametrize("model_class", ALGOS)
def test_learn_stops_at_its_budget_inside_an_endless_episode(model_class):
    model = _small(model_class, _Endless())
    model.learn(50)  # trains once per episode by default, and this episode never ends
    assert model.num_timesteps == 50 and model._n_updates > 0  # it trained on the steps of the unfinished episode
    model.learn(30, reset_num_timesteps=False)
    buffer = model.replay_buffer
    assert model.num_timesteps == 80 and buffer.pos == 80
    # a rollout ends after a whole step: the next learn() goes on from the last observation stored
    np.testing.assert_array_equal(buffer.observations[50], buffer.next_observations[49])
    np.testing.assert_array_equal(buffer.next_observations[79], model._last_obs)


@pytest.mark.parametrize("model_class", ALGOS)
def test_a_time_limited_episode_is_cut_at_the_budget_in_steps_of_train_freq_only(model_class):
    episodes = _small(model_class, gym.wrappers.TimeLimit(_Endless(), 40))
    episodes.learn(50)
    assert episodes.num_timesteps == 50  # not the end of the second episode, at 80
    steps = _small(model_class, gym.wrappers.TimeLimit(_Endless(), 40), train_freq=16)
    steps.learn(50)
    assert steps.num_timesteps == 64  # SB3's rule: the last rollout of 16 steps is collected whole


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize(
    "observation_space, action_space, match",
    [
        (None, gym.spaces.Box(-np.inf, np.inf, (2,)), "needs finite action bounds, got Box"),
        (None, gym.spaces.Box(np.array([-1.0, -np.inf]), np.array([1.0, 1.0])), "needs finite action bounds"),
        (gym.spaces.Box(-1.0, 1.0, (0,)), None, "needs at least one observation dimension"),
        (None, gym.spaces.Box(-1.0, 1.0, (0,)), "needs at least one action dimension"),
    ],
)
def test_spaces_with_no_range_or_no_dimension_are_refused_by_name(model_class, observation_space, action_space, match):
    with pytest.raises(ValueError, match=f"{model_class.__name__} {match}"):
        _small(model_class, _Endless(observation_space, action_space))


class _Recording(_Endless):
    """:class:`_Endless` with actions of four dimensions, two of them a single value each; it keeps what it is sent."""

    def __init__(self):
        super().__init__(action_space=gym.spaces.Box(np.float32([-1, 0.5, 0, -2]), np.float32([1, 0.5, 0, 2])))
        self.actions = []

    def step(self, action):
        self.actions.append(np.asarray(action))
        return super().step(action)


@pytest.mark.parametrize("model_class", ALGOS)
def test_an_action_dimension_of_zero_width_is_refused_when_built_with_a_wrapper_that_works(model_class):
    # low == high: actions are scaled to [-1, 1] by the width, so they became NaN at the first step
    named = re.escape("dimension(s) [1, 2] (low=[0.5, 0.0], high=[0.5, 0.0]) have low == high")
    with pytest.raises(ValueError, match=named) as refused:
        _small(model_class, _Recording())
    message = str(refused.value)
    assert message.startswith(f"{model_class.__name__} needs action bounds with low < high") and "widen" in message
    # the wrapper the message suggests leaves those dimensions out and sends the environment their one value
    env = _Recording()
    wrapped = eval(message.split("e.g. ")[1].split("; if")[0], {"gymnasium": gym, "np": np, "env": env})
    model = _small(model_class, wrapped)
    assert model.action_space == gym.spaces.Box(np.float32([-1, -2]), np.float32([1, 2]))
    model.learn(30)
    sent = np.stack(env.actions)
    assert sent.shape == (30, 4) and (sent[:, 1] == 0.5).all() and (sent[:, 2] == 0.0).all()
    assert np.isfinite(sent).all() and np.abs(sent[:, 3]).max() > 1.0  # the kept dimensions keep their own range
    # every dimension of one value: nothing to choose
    with pytest.raises(ValueError, match=r"low == high.*nothing to choose: widen the bounds"):
        _small(model_class, _Endless(action_space=gym.spaces.Box(0.0, 0.0, (2,))))


@pytest.mark.parametrize("model_class", ALGOS)
def test_the_policies_refuse_action_bounds_that_are_infinite_or_inverted(model_class):
    # the algorithms meet SB3's assertion on infinite bounds first; a policy built alone checks them itself
    policy_class, observation_space = model_class.policy_aliases["MlpPolicy"], gym.spaces.Box(-1.0, 1.0, (2,))
    name = model_class.__name__
    infinite = gym.spaces.Box(np.float32([-1.0, -1.0]), np.float32([1.0, np.inf]))
    named = re.escape("dimension(s) [1] (low=[-1.0], high=[inf]) are not finite")
    with pytest.raises(ValueError, match=rf"{name} needs finite action bounds.*{named}"):
        policy_class.check_spaces(observation_space, infinite)
    inverted = gym.spaces.Box(-1.0, 1.0, (3,))
    inverted.low[2], inverted.high[2] = 1.0, -1.0  # gymnasium refuses low > high when built, not when changed after
    with pytest.raises(ValueError, match=rf"{name} needs action bounds with low < high.*\[2\].*have low > high. Swap"):
        policy_class.check_spaces(observation_space, inverted)
    with pytest.raises(ValueError, match="low > high"):
        _small(model_class, _Endless(action_space=inverted))
