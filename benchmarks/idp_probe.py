"""What limits PIP on InvertedDoublePendulum-v5 (the episode ends when the poles fall): the learned model or the rest?

PIP with its defaults learns ``--steps`` steps on ``InvertedDoublePendulum-v5``, with its learned dynamics model
(``--model learned``) or with the true MuJoCo model (``--model true``: each prediction sets the simulator to the
observed state, which the observation determines up to the clipping of velocities at 10, and steps it as the
environment does). Every ``--eval-every`` steps, ``--eval-episodes`` deterministic episodes; one JSON record per
evaluation (steps, mean return, mean episode length, seconds so far):

    python benchmarks/idp_probe.py --model learned --steps 6000 --eval-every 1000 --eval-episodes 5
    python benchmarks/idp_probe.py --model true --steps 3000 --eval-every 500 --eval-episodes 3

``--no-termination-model`` runs PIP without its termination model (``termination_model=False``), as PIP was before
it had one. ``--pip-kwargs`` (a JSON object) changes PIP's other arguments, e.g. an ensemble that scores plans by its
most pessimistic member:

    python benchmarks/idp_probe.py \
        --pip-kwargs '{"dynamics_model": "ensemble", "policy_kwargs": {"ensemble_aggregation": "min"}}'

The measurements are in docs/task_suite.md.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch as th
from torch import nn

from sb3_pip.experiments.arguments import json_object

ENV_ID = "InvertedDoublePendulum-v5"


class TrueModel(nn.Module):
    """The environment's own simulator as a batched dynamics model ``(obs, action) -> next_obs`` (a loop over the
    batch: slow, for a diagnosis only)."""

    def __init__(self) -> None:
        super().__init__()
        import gymnasium as gym

        self.env = gym.make(ENV_ID).unwrapped
        self.env.reset(seed=0)

    def forward(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        import mujoco

        shape = obs.shape[:-1]
        states = obs.reshape(-1, obs.shape[-1]).double().cpu().numpy()
        actions = np.broadcast_to(action.reshape(-1, action.shape[-1]).double().cpu().numpy(), (len(states), action.shape[-1]))
        out = np.empty_like(states)
        model, data = self.env.model, self.env.data
        for i, (state, act) in enumerate(zip(states, actions, strict=True)):
            data.qpos[0] = state[0]
            data.qpos[1:] = np.arctan2(state[1:3], state[3:5])  # the observation holds sin and cos of the angles
            data.qvel[:] = state[5:8]
            data.ctrl[:] = act
            mujoco.mj_forward(model, data)
            for _ in range(self.env.frame_skip):
                mujoco.mj_step(model, data)
            out[i] = self.env._get_obs()
        return th.as_tensor(out, dtype=obs.dtype).reshape(*shape, obs.shape[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", choices=("learned", "true"), default="learned")
    parser.add_argument("--steps", type=int, default=6000)
    parser.add_argument("--eval-every", type=int, default=1000)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--no-termination-model", action="store_true", help="PIP without its termination model (termination_model=False)"
    )
    parser.add_argument("--pip-kwargs", type=json_object, default={}, metavar="JSON", help="PIP arguments (JSON object)")
    args = parser.parse_args()
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_pip import PIP

    if args.model == "true" and "dynamics_model" in args.pip_kwargs:
        parser.error("--model true is the dynamics model: leave dynamics_model out of --pip-kwargs")
    env = make_vec_env(ENV_ID, seed=args.seed)
    dynamics = TrueModel() if args.model == "true" else "learned"
    termination_model = not args.no_termination_model
    kwargs = {"dynamics_model": dynamics, "termination_model": termination_model, **args.pip_kwargs}
    model = PIP("MlpPolicy", env, seed=args.seed, **kwargs)
    start = time.perf_counter()
    while model.num_timesteps < args.steps:
        model.learn(args.eval_every, reset_num_timesteps=False)
        eval_env = make_vec_env(ENV_ID, n_envs=args.eval_episodes, seed=100 + args.seed)
        returns, lengths = evaluate_policy(model, eval_env, n_eval_episodes=args.eval_episodes, return_episode_rewards=True)
        record = dict(
            model=args.model,
            termination_model=termination_model,
            seed=args.seed,
            pip_kwargs=args.pip_kwargs,
            steps=int(model.num_timesteps),
            mean_return=float(np.mean(returns)),
            mean_length=float(np.mean(lengths)),
            seconds=round(time.perf_counter() - start, 1),
        )
        print(json.dumps(record), flush=True)


if __name__ == "__main__":
    main()
