"""Image observations and CnnPolicy: an error that says PIP does not work on pixels yet, shows the shape the environment
gives (not the one after SB3's transpose) and names what works; no advice to flatten the image."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_pip import CACLA, PIP, PIPPolicy
from sb3_pip.common.images import is_image_space

ALGORITHMS = [PIP, CACLA]
IMAGE_ID = "sb3_pip_tests/CarRacingLike-v0"


class ImageEnv(gym.Env):
    """``CarRacing-v3``'s spaces: 96 x 96 RGB frames, three continuous actions."""

    metadata = {"render_modes": ["rgb_array"]}
    observation_space = spaces.Box(0, 255, (96, 96, 3), np.uint8)
    action_space = spaces.Box(np.array([-1.0, 0.0, 0.0], np.float32), np.array([1.0, 1.0, 1.0], np.float32))

    def __init__(self, render_mode=None):
        self.render_mode = render_mode

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


class ChannelsFirstEnv(ImageEnv):
    observation_space = spaces.Box(0, 255, (3, 64, 64), np.uint8)


class DictImageEnv(ImageEnv):
    observation_space = spaces.Dict(
        {"pixels": spaces.Box(0, 255, (48, 64, 3), np.uint8), "speed": spaces.Box(-1.0, 1.0, (1,), np.float32)}
    )


if IMAGE_ID not in gym.registry:
    gym.register(IMAGE_ID, entry_point=ImageEnv, max_episode_steps=10)


def check_message(error: pytest.ExceptionInfo, name: str, shape: str) -> str:
    message = str(error.value)
    assert f"{name} does not work on pixels yet" in message
    assert shape in message, message
    assert "flatten it" not in message  # the advice for other multi-dimensional Boxes
    assert "state-based" in message and "ObservationWrapper" in message  # what works
    return message


@pytest.mark.parametrize("model_class", ALGORITHMS)
@pytest.mark.parametrize(
    "make_env",
    [ImageEnv, lambda: DummyVecEnv([ImageEnv]), lambda: IMAGE_ID],
    ids=["env", "vec_env", "env_id"],
)
def test_an_image_observation_is_refused_with_its_own_shape(model_class, make_env):
    with pytest.raises(ValueError) as error:
        model_class("MlpPolicy", make_env())
    message = check_message(error, model_class.__name__, "(96, 96, 3)")
    assert "(3, 96, 96)" not in message  # not the shape after SB3's VecTransposeImage


def test_the_short_form_with_an_image_env_id_is_refused():
    with pytest.raises(ValueError) as error:
        PIP(IMAGE_ID)
    check_message(error, "PIP", "(96, 96, 3)")


def test_a_channels_first_image_is_refused_as_given():
    with pytest.raises(ValueError) as error:
        PIP("MlpPolicy", ChannelsFirstEnv())
    check_message(error, "PIP", "(3, 64, 64)")


def test_an_image_entry_of_a_dict_observation_is_named():
    with pytest.raises(ValueError) as error:
        PIP("MultiInputPolicy", DictImageEnv())
    message = check_message(error, "PIP", "(48, 64, 3)")
    assert "'pixels'" in message


@pytest.mark.parametrize("model_class", ALGORITHMS)
@pytest.mark.parametrize("arguments", [("CnnPolicy", "ContinuousGridWorld-v0"), ("CnnPolicy",)], ids=["env", "short_form"])
def test_cnn_policy_gets_the_image_error(model_class, arguments):
    with pytest.raises(ValueError) as error:
        model_class(*arguments)
    message = str(error.value)
    assert f"{model_class.__name__} has no CnnPolicy: it does not work on pixels yet" in message
    assert "unknown" not in message and "state-based" in message


def test_the_policy_built_on_its_own_refuses_an_image_space():
    with pytest.raises(ValueError) as error:
        PIPPolicy(ImageEnv.observation_space, ImageEnv.action_space, lambda _: 1e-3)
    check_message(error, "PIP", "(96, 96, 3)")


def test_what_counts_as_an_image():
    assert is_image_space(spaces.Box(0, 255, (96, 96, 3), np.uint8))
    assert is_image_space(spaces.Box(0, 255, (3, 64, 64), np.uint8))
    assert is_image_space(spaces.Box(0, 255, (84, 84), np.uint8))  # grayscale
    assert not is_image_space(spaces.Box(0.0, 1.0, (2, 2)))  # a float matrix: flattening it is fine
    assert not is_image_space(spaces.Box(0, 255, (5,), np.uint8))
    assert not is_image_space(spaces.Box(0, 10, (4, 4, 3), np.uint8))


def test_a_state_env_still_builds():
    model = PIP("MlpPolicy", "ContinuousGridWorld-v0", learning_starts=0, dynamics_model="perfect")
    assert model.observation_space.shape == (2,)
