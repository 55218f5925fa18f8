"""Planning visualisations (Fig. 2 of the paper): plot functions, ``sb3-pip visualize`` and the TensorBoard callback."""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest
import torch as th
from matplotlib.figure import Figure

from sb3_pip import CACLA, PIP
from sb3_pip.cli import main
from sb3_pip.visualize import (
    GRID_WORLD_ID,
    PENDULUM_ID,
    PlanVisualizationCallback,
    _wrap_for_plot,
    default_gridworld_starts,
    env_id_for,
    load_pip_model,
    plot_gridworld_plans,
    plot_model,
    plot_pendulum_values,
)

PLAN_LENGTH = 5


def tiny_pip(env_id: str, **kwargs) -> PIP:
    planner = dict(n_particles=10, n_iterations=1, plan_length=PLAN_LENGTH, n_neighbors=5)
    return PIP(
        "MlpPolicy",
        env_id,
        dynamics_model="perfect",
        learning_starts=0,
        seed=0,
        policy_kwargs=dict(net_arch=[8], planner_kwargs=planner),
        **kwargs,
    )


@pytest.fixture(scope="module")
def grid_model() -> PIP:
    return tiny_pip(GRID_WORLD_ID)


@pytest.fixture(scope="module")
def pendulum_model() -> PIP:
    return tiny_pip(PENDULUM_ID)


def lines(ax, gid: str) -> list:
    return [line for line in ax.get_lines() if line.get_gid() == gid]


def test_gridworld_plans_figure(grid_model: PIP) -> None:
    fig = plot_gridworld_plans(grid_model)
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    values = [image for image in ax.images if image.get_gid() == "value"]
    assert len(values) == 1 and values[0].get_array().shape == (101, 101)
    # the heat map is the critic's value of the grid states
    expected = grid_model.policy.critic.values(th.tensor([[0.0, 0.0], [1.0, 0.0], [0.5, 0.5]])).detach().numpy()
    image = np.asarray(values[0].get_array())
    np.testing.assert_allclose([image[0, 0], image[0, 100], image[50, 50]], expected, rtol=1e-5, atol=1e-6)

    trajectories, plans = lines(ax, "trajectory"), lines(ax, "plan")
    assert len(trajectories) == 8 and len(plans) == 3 * 8
    assert all(line.get_linestyle() == "-" for line in trajectories)
    assert all(line.get_linestyle() == ":" for line in plans)
    for line, start in zip(trajectories, default_gridworld_starts(), strict=True):
        xy = np.asarray(line.get_xydata())
        assert xy.shape == (16, 2)  # the start and the 15 steps of the time limit
        np.testing.assert_allclose(xy[0], start, atol=1e-6)
        assert np.all((xy >= 0) & (xy <= 1))
    for index, line in enumerate(plans):
        xy = np.asarray(line.get_xydata())
        assert xy.shape == (PLAN_LENGTH + 1, 2)
        np.testing.assert_allclose(xy[0], default_gridworld_starts()[index // 3], atol=1e-6)
        assert np.all(np.abs(np.diff(xy, axis=0)) <= 0.1 + 1e-6)  # the perfect model's bounded moves
    # one colour per start, shared by its plans and its trajectory
    assert len({line.get_color() for line in trajectories}) == 8
    assert plans[0].get_color() == trajectories[0].get_color()
    starts = [collection for collection in ax.collections if collection.get_gid() == "starts"]
    assert len(starts) == 1 and starts[0].get_offsets().shape == (8, 2)
    assert any(patch.get_gid() == "goal" for patch in ax.patches)
    assert ax.get_title() and ax.get_xlabel() == "x" and ax.get_ylabel() == "y"


def test_gridworld_custom_starts_axes_and_planner_memory(grid_model: PIP) -> None:
    policy = grid_model.policy
    policy.reset_planners()
    grid_model.predict(np.array([0.2, 0.3], dtype=np.float32), episode_start=np.ones(1, dtype=bool), deterministic=True)
    memory, last_plan = policy.eval_planner.warm_plan.clone(), policy.last_plan

    outer = Figure()
    ax = outer.add_subplot()
    fig = plot_gridworld_plans(grid_model, starts=[(0.1, 0.9), (0.7, 0.2)], n_best=2, resolution=0.05, ax=ax)
    assert fig is outer
    assert ax.images[0].get_array().shape == (21, 21)
    assert len(lines(ax, "trajectory")) == 2 and len(lines(ax, "plan")) == 4
    # the agent's own planning state is as it was
    assert th.equal(policy.eval_planner.warm_plan, memory) and policy.last_plan is last_plan


def test_pendulum_values_figure(pendulum_model: PIP) -> None:
    fig = plot_pendulum_values(pendulum_model)
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.images[0].get_gid() == "value" and ax.images[0].get_array().shape == (161, 181)
    trajectories = lines(ax, "trajectory")
    assert len(trajectories) == 4
    for line in trajectories:
        x, y = line.get_xdata(), line.get_ydata()
        assert np.sum(~np.isnan(x)) == 101  # the start and the 100 steps of the time limit
        assert abs(x[0]) >= np.pi / 2 - 1e-5 and y[0] == 0  # lower-half start at rest
        assert np.nanmax(np.abs(x)) <= np.pi and np.nanmax(np.abs(y)) <= 8
    assert any(patch.get_gid() == "balance" for patch in ax.patches)
    assert "velocity" in ax.get_ylabel() and ax.get_title()

    fig = plot_pendulum_values(pendulum_model, starts=[(np.pi, 0.0), (-2.0, 1.0)], grid_size=(11, 9))
    ax = fig.axes[0]
    assert ax.images[0].get_array().shape == (9, 11)
    trajectories = lines(ax, "trajectory")
    assert len(trajectories) == 2
    assert trajectories[0].get_xdata()[0] == pytest.approx(-np.pi, abs=1e-5)  # pi normalised to [-pi, pi)
    assert (trajectories[1].get_xdata()[0], trajectories[1].get_ydata()[0]) == pytest.approx((-2.0, 1.0), abs=1e-5)


def test_wrap_and_env_ids() -> None:
    x, y = _wrap_for_plot(np.array([3.0, 3.2, 3.4]), np.array([1.0, 2.0, 3.0]))
    assert np.isnan(x[1]) and np.isnan(y[1]) and x[2] == pytest.approx(3.2 - 2 * np.pi)
    from gymnasium import spaces

    assert env_id_for(spaces.Box(0, 1, (2,))) == GRID_WORLD_ID
    assert env_id_for(spaces.Box(-1, 1, (3,))) == PENDULUM_ID
    assert env_id_for(spaces.Box(-1, 1, (3,)), "sparse_envs:ContinuousGridWorld-v0") == GRID_WORLD_ID
    with pytest.raises(ValueError, match="observation shape"):
        env_id_for(spaces.Box(-1, 1, (5,)))
    with pytest.raises(ValueError, match="No planning visualisation"):
        env_id_for(spaces.Box(0, 1, (2,)), "CartPole-v1")
    with pytest.raises(ValueError, match="need a PIP model"):
        plot_gridworld_plans(object())


@pytest.mark.slow
def test_cli_writes_png(tmp_path, grid_model: PIP, pendulum_model: PIP, capsys) -> None:
    grid_path, pendulum_path = str(tmp_path / "grid.zip"), str(tmp_path / "pendulum.zip")
    grid_model.save(grid_path)
    pendulum_model.save(pendulum_path)
    out = tmp_path / "figs" / "grid.png"
    assert main(["visualize", grid_path, "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["visualize", pendulum_path, "--seed", "3", "--dpi", "50"]) == 0  # default --out: next to the model
    assert (tmp_path / "pendulum-plans.png").read_bytes()[:4] == b"\x89PNG"
    assert "Wrote" in capsys.readouterr().out

    model, env_id = load_pip_model(pendulum_path)
    assert env_id == PENDULUM_ID and isinstance(model, PIP)
    assert len(lines(plot_model(model).axes[0], "trajectory")) == 4


def test_cli_errors(tmp_path, grid_model: PIP, capsys) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("not a model")
    cacla_path = str(tmp_path / "cacla.zip")
    CACLA("MlpPolicy", GRID_WORLD_ID, policy_kwargs=dict(net_arch=[8])).save(cacla_path)
    grid_path = str(tmp_path / "grid.zip")
    grid_model.save(grid_path)
    for args, message in (
        ([str(text)], "not a saved Stable-Baselines3 model"),
        ([str(tmp_path / "missing.zip")], "is not a file"),
        ([cacla_path], "is not a PIP model"),
        ([grid_path, "--env", "CartPole-v1"], "No planning visualisation"),
        ([], "MODEL_PATH"),
    ):
        with pytest.raises(SystemExit) as exit_:
            main(["visualize", *args])
        assert exit_.value.code == 2
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "visualize" in capsys.readouterr().out


def test_callback_logs_figure_to_tensorboard(tmp_path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = tiny_pip(GRID_WORLD_ID, tensorboard_log=str(tmp_path), gradient_steps=1, batch_size=8)
    callback = PlanVisualizationCallback(freq=15, plot_kwargs=dict(starts=[(0.0, 0.0), (1.0, 1.0)], n_best=1))
    model.learn(30, callback=callback, tb_log_name="vis")
    assert callback.eval_env_id == GRID_WORLD_ID and callback.n_figures == 2
    (event_file,) = glob.glob(os.path.join(str(tmp_path), "vis_1", "events.out.tfevents.*"))
    events = EventAccumulator(event_file, size_guidance={"images": 0})
    events.Reload()
    assert "planner/plans" in events.Tags()["images"]
    assert [event.step for event in events.Images("planner/plans")] == [15, 30]

    with pytest.raises(ValueError, match="No planning visualisation"):
        PlanVisualizationCallback(eval_env_id="CartPole-v1")
