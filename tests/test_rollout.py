"""The learned models' fused rollout gives the states of forward() applied step after step."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from torch import nn

from sb3_pip.common.dynamics import EnsembleDynamics, LearnedDynamics, step_by_step, unroll

OBS = spaces.Box(np.array([-1.0, -1.0, -8.0], dtype=np.float32), np.array([1.0, 1.0, 8.0], dtype=np.float32))
ACT = spaces.Box(np.array([-2.0, -1.0], dtype=np.float32), np.array([2.0, 1.0], dtype=np.float32))


def with_normalisers(model: LearnedDynamics | EnsembleDynamics) -> LearnedDynamics | EnsembleDynamics:
    """Normaliser statistics far from 0 and 1, so that folding them in is exercised."""
    generator = th.Generator().manual_seed(1)
    for name in ("obs", "act", "delta"):
        mean, std = getattr(model, f"{name}_mean"), getattr(model, f"{name}_std")
        mean.copy_(th.randn(mean.shape, generator=generator))
        std.copy_(0.1 + 3 * th.rand(std.shape, generator=generator))
    return model


MODELS = {
    "mlp": lambda: LearnedDynamics(OBS, ACT, net_arch=(16, 8)),
    "mlp_one_layer": lambda: LearnedDynamics(OBS, ACT, net_arch=()),
    "mlp_tanh_angles": lambda: LearnedDynamics(OBS, ACT, net_arch=(16,), activation_fn=nn.Tanh, angle_pairs=((0, 1),)),
    "mlp_unclipped": lambda: LearnedDynamics(OBS, ACT, net_arch=(16, 16), clip_to_observation_space=False),
    "ensemble": lambda: EnsembleDynamics(OBS, ACT, n_members=3, net_arch=(16, 8), angle_pairs=((0, 1),)),
    "ensemble_one_layer": lambda: EnsembleDynamics(OBS, ACT, n_members=2, net_arch=()),
}


@pytest.mark.parametrize("name", list(MODELS))
def test_rollout_matches_forward_step_by_step(name: str) -> None:
    th.manual_seed(0)
    model = with_normalisers(MODELS[name]())
    obs = th.as_tensor(np.stack([OBS.sample() for _ in range(7)]))
    actions = th.rand(7, 4, 2) * 4 - 2
    expected = step_by_step(model, obs, actions)
    fused = model.rollout(obs, actions)
    assert fused.shape == expected.shape == ((3,) if name == "ensemble" else (2,) if "ensemble" in name else ()) + (7, 4, 3)
    th.testing.assert_close(fused, expected, rtol=1e-4, atol=1e-4)
    th.testing.assert_close(unroll(model, obs, actions), expected, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("name", ["mlp", "ensemble"])
def test_a_large_batch_is_unrolled_step_by_step_with_the_same_states(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    th.manual_seed(0)
    model = with_normalisers(MODELS[name]())
    obs, actions = th.as_tensor(np.stack([OBS.sample() for _ in range(11)])), th.rand(11, 3, 2)
    fused = model.rollout(obs, actions)
    monkeypatch.setattr(type(model), "fused_rollout_rows", 10)  # 11 rows: past it
    looped = model.rollout(obs, actions)
    th.testing.assert_close(looped, step_by_step(model, obs, actions), rtol=0, atol=0)
    th.testing.assert_close(looped, fused, rtol=1e-4, atol=1e-4)


def test_a_subclass_with_its_own_network_is_unrolled_step_by_step() -> None:
    class Doubled(LearnedDynamics):
        def _net_forward(self, x: th.Tensor) -> th.Tensor:
            return 2 * self.net(x)

    model = Doubled(OBS, ACT, net_arch=(8,))
    assert model.affine_layers() is None
    obs, actions = th.zeros(2, 3), th.ones(2, 3, 2)
    th.testing.assert_close(model.rollout(obs, actions), step_by_step(model, obs, actions))


def test_a_module_without_rollout_is_unrolled_with_forward() -> None:
    class Drift(nn.Module):
        def forward(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
            return obs + action.sum(-1, keepdim=True)

    states = unroll(Drift(), th.zeros(2, 1), th.ones(2, 3, 2))
    th.testing.assert_close(states, th.tensor([[[2.0], [4.0], [6.0]]] * 2))
