import numpy as np
import torch as th
from gymnasium import spaces

from sb3_pip.common.box_scaling import box_scaling


def test_bounded_dimensions_map_onto_minus_one_one_and_the_others_stay():
    big = float(np.finfo(np.float32).max)
    space = spaces.Box(
        low=np.array([0.0, -2.0, -np.inf, -big, 3.0], dtype=np.float32),
        high=np.array([4.0, 2.0, np.inf, big, 3.0], dtype=np.float32),
    )
    center, half = box_scaling(space)
    x = th.tensor([[0.0, -2.0, 7.0, 5.0, 3.0], [4.0, 2.0, -7.0, -5.0, 3.0]])
    scaled = (x - center) / half
    assert th.equal(scaled[:, :2], th.tensor([[-1.0, -1.0], [1.0, 1.0]]))
    # infinite, float32-max and empty (low == high) bounds: left as they are, never divided by 0
    assert th.equal(scaled[:, 2:], x[:, 2:])
    assert center.dtype == half.dtype == th.float32
