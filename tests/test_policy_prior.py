"""The world model's policy prior: an actor that learns to make the plans the planner scores best, and whose plan
every search tries (the planners' ``proposals``)."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_pip import PIP
from sb3_pip.common.planners import CEMPlanner, MPPIPlanner, PSOPlanner
from sb3_pip.common.world_model import FitContext
from sb3_pip.common.world_model.policy_prior import PolicyPriorPart, PriorActor
from tests.algorithms import FAST_PLANNER, SMALL_NET

#: small networks and a small swarm: these tests check what is learned and planned, not how well
SMALL = dict(
    learning_starts=100, policy_kwargs=dict(net_arch=SMALL_NET, planner_kwargs=FAST_PLANNER), dynamics_kwargs=dict(epochs=5)
)
OBS = spaces.Box(-np.inf, np.inf, (3,), np.float32)
ACTIONS = spaces.Box(np.array([-1.0, 0.0], np.float32), np.array([1.0, 4.0], np.float32))
PLANNERS = [
    (PSOPlanner, dict(n_particles=4, n_iterations=1, n_neighbors=4)),
    (CEMPlanner, dict(n_particles=4, n_iterations=1, n_elites=2)),
    (MPPIPlanner, dict(n_particles=4, n_iterations=1, n_elites=2)),
]


def target_objective(target: th.Tensor):
    """Per-step values -|a_n - target_n|^2 of plans ``(B, P, N, A)``: the best plan, scoring 0, is ``target``."""
    return lambda plans: -((plans - target[:, None]) ** 2).sum(dim=-1)


@pytest.mark.parametrize(("planner_class", "kwargs"), PLANNERS, ids=["pso", "cem", "mppi"])
def test_a_proposal_is_tried_in_the_search(planner_class, kwargs):
    """With 4 candidates and one iteration no search finds a given plan by chance; proposed, it is found exactly
    (MPPI returns an elite drawn by weight, so there the proposal is among the plans it scored)."""
    planner = planner_class(ACTIONS.low, ACTIONS.high, plan_length=3, **kwargs)
    target = th.tensor([[[0.3, 1.0], [-0.7, 3.5], [0.0, 0.25]], [[1.0, 4.0], [0.1, 0.2], [-1.0, 0.0]]])
    generator = th.Generator().manual_seed(0)
    without = planner.plan(target_objective(target), 2, generator=generator, memory=False)
    assert (without.best_value < -1e-3).all()
    generator = th.Generator().manual_seed(0)
    proposals = target[:, None]  # (B, 1, N, A)
    result = planner.plan(target_objective(target), 2, generator=generator, memory=False, proposals=proposals)
    if planner_class is MPPIPlanner:
        scored = result.plans.reshape(2, -1, 3, 2)
        assert th.isclose(((scored - target[:, None]) ** 2).sum(dim=(-2, -1)).amin(dim=1), th.zeros(2)).all()
    else:
        assert th.equal(result.best_plan, target) and th.equal(result.best_value, th.zeros(2))


def test_proposals_outside_the_bounds_are_clipped_and_wrong_shapes_refused():
    planner = PSOPlanner(ACTIONS.low, ACTIONS.high, plan_length=2, n_particles=3, n_iterations=1, n_neighbors=3)
    far = th.full((1, 1, 2, 2), 10.0)
    result = planner.plan(target_objective(far[:, 0]), 1, memory=False, proposals=far)
    assert th.equal(result.best_plan, th.tensor([[[1.0, 4.0], [1.0, 4.0]]]))
    with pytest.raises(ValueError, match="proposals"):
        planner.plan(target_objective(far[:, 0]), 1, proposals=far[:, :, :1])


def samples(obs: th.Tensor) -> ReplayBufferSamples:
    n = len(obs)
    return ReplayBufferSamples(obs, th.zeros(n, 2), obs, th.zeros(n, 1), th.zeros(n, 1))


def test_the_prior_learns_the_actions_its_score_asks_for():
    """Scored by -|pi(s) - a*(s)|^2 for an a*(s) inside the box, the actor's actions go to a*(s); its weights only
    (the scoring function's own parameter gets no gradient)."""
    th.manual_seed(0)
    part = PolicyPriorPart(OBS, ACTIONS, learning_rate=3e-3, net_arch=(32, 32))
    assert not part.is_active
    other = th.zeros(1, requires_grad=True)

    def wanted(obs):
        return th.stack((th.tanh(obs[:, 0]), 2.0 + obs[:, 1].clamp(-1, 1)), dim=-1)

    def scores(obs, actor):
        return -((actor(obs) - wanted(obs)) ** 2).sum(dim=-1) + 0.0 * other

    context = FitContext(0, policy_scores=scores)
    generator = th.Generator().manual_seed(1)
    before = None
    for _ in range(300):
        obs = th.randn(64, 3, generator=generator)
        if before is None:
            before = scores(obs, part.actor).mean().item()
        part.fit_batches([samples(obs)], context)
    obs = th.randn(256, 3, generator=generator)
    assert part.is_active and int(part.updates) == 300
    assert scores(obs, part.actor).mean().item() > 0.05 * before  # a twentieth of the error, or less
    assert other.grad is None
    actions = part.actor(10.0 * obs)
    assert (actions >= th.as_tensor(ACTIONS.low)).all() and (actions <= th.as_tensor(ACTIONS.high)).all()


def test_the_prior_refuses_a_score_it_cannot_learn_from():
    part = PolicyPriorPart(OBS, ACTIONS)
    obs = th.zeros(4, 3)
    with pytest.raises(ValueError, match="policy_scores"):
        part.fit_batches([samples(obs)], FitContext(0))
    constant = th.ones(1, requires_grad=True)
    with pytest.raises(ValueError, match="differentiable dynamics model"):
        part.fit_batches([samples(obs)], FitContext(0, policy_scores=lambda o, actor: constant.expand(len(o))))
    with pytest.raises(ValueError, match="non-finite"):
        part.fit_batches([samples(obs)], FitContext(0, policy_scores=lambda o, actor: actor(o).sum(-1) * np.inf))
    assert not part.is_active
    with pytest.raises(ValueError, match="net_arch"):
        PriorActor(OBS, ACTIONS, net_arch=())


def test_pip_learns_a_prior_whose_plan_every_search_tries(tmp_path):
    model = PIP("MlpPolicy", "Pendulum-v1", seed=0, policy_prior=True, **SMALL).learn(300)
    prior, policy = model.world_model.policy_prior, model.policy
    assert prior is not None and prior.is_active and "train/policy_prior_score" in model.logger.name_to_value
    assert "policy_prior.optimizer" in model.world_model.optimizers()
    obs = th.as_tensor(np.stack([model.env.observation_space.sample() for _ in range(5)]))
    proposals = policy.prior_proposals(obs)
    assert proposals.shape == (5, 1, policy.planner.plan_length, 1)
    # the score the prior learns is the planner's score of its plan
    discounts = policy.planner.discount ** th.arange(policy.planner.plan_length, dtype=th.float32)
    with th.no_grad():
        planned = (policy.plan_values(obs, proposals)[:, 0] * discounts).sum(-1)
        assert th.allclose(policy.policy_scores(obs, prior.actor), planned, atol=1e-4)
    # every search tried it: the best plan found scores at least as much
    policy.plan(obs, deterministic=True, memory=False)
    assert (policy.last_plan.best_value >= planned - 1e-4).all()
    # saved and loaded with its weights and optimizer, it proposes and plans the same
    model.save(tmp_path / "pip.zip")
    loaded = PIP.load(tmp_path / "pip.zip")
    assert th.equal(loaded.policy.prior_proposals(obs), proposals)
    moments = [part.optimizer.state_dict()["state"][0]["exp_avg"] for part in (prior, loaded.world_model.policy_prior)]
    assert th.equal(*moments)
    for row in obs.numpy():
        assert np.array_equal(model.predict(row, deterministic=True)[0], loaded.predict(row, deterministic=True)[0])


def test_an_ensemble_prior_unrolls_through_the_members_mean():
    model = PIP("MlpPolicy", "Pendulum-v1", seed=0, dynamics_model="ensemble", policy_prior=True, **SMALL).learn(200)
    obs = th.zeros(2, 3)
    with th.no_grad():
        step = model.policy.model_step(obs, th.zeros(2, 1))
        assert th.allclose(step, model.policy.dynamics(obs, th.zeros(2, 1)).mean(dim=0))
    assert model.world_model.policy_prior.is_active and model.policy.prior_proposals(obs).shape[:2] == (2, 1)


def test_the_prior_needs_a_model_with_a_gradient():
    with pytest.raises(ValueError, match="policy_prior=True"):
        PIP("MlpPolicy", "SparsePendulum-v0", dynamics_model="perfect", policy_prior=True)
    with pytest.raises(ValueError, match="policy_prior"):
        PIP("MlpPolicy", "Pendulum-v1", policy_prior="yes")


def test_the_prior_is_off_by_default():
    """Without ``policy_prior=True`` the world model has no such part, and the planners get no proposals."""
    model = PIP("MlpPolicy", "Pendulum-v1", seed=0, **SMALL)
    assert model.world_model.policy_prior is None
    assert model.policy.prior_proposals(th.zeros(1, 3)) is None


def test_the_prior_proposes_its_plan_and_draws_around_it():
    kwargs = dict(n_proposals=4, proposal_noise=0.5, net_arch=(16,))
    model = PIP("MlpPolicy", "Pendulum-v1", seed=0, policy_prior=True, policy_prior_kwargs=kwargs, **SMALL).learn(200)
    policy, prior = model.policy, model.world_model.policy_prior
    obs = th.as_tensor(np.stack([model.env.observation_space.sample() for _ in range(3)]))
    generators = policy.row_generators(obs)
    proposals = policy.prior_proposals(obs, policy.eval_planner, generators)
    assert proposals.shape == (3, 4, policy.planner.plan_length, 1)
    assert th.equal(proposals[:, 0], prior.propose(obs, policy.model_step, policy.planner.plan_length)[:, 0])
    assert (proposals[:, 1:] != proposals[:, :1]).any() and (proposals.abs() <= 2.0).all()
    # drawn from the per-row generators of deterministic planning: the same observation, the same proposals
    assert th.equal(policy.prior_proposals(obs, policy.eval_planner, policy.row_generators(obs)), proposals)
    row = obs[1].numpy()
    assert np.array_equal(model.predict(row, deterministic=True)[0], model.predict(row, deterministic=True)[0])
    with pytest.raises(ValueError, match="n_proposals"):
        PIP("MlpPolicy", "Pendulum-v1", policy_prior=True, policy_prior_kwargs=dict(n_proposals=0))
