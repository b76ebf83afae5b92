"""A2C: advantages against a plain loop, the loss against a hand computation, policies, statistics, learning."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from envs_mjx.point_mass import PointMassConfig
from sgd_jax import train
from sgd_jax.agents import a2c
from sgd_jax.agents.a2c import networks
from sgd_jax.agents.a2c.networks import Categorical, ClippedGaussian, NetworkConfig, NetworkOutput, TanhGaussian


def _python_advantages(rewards, values, next_values, terminations, dones, gamma, lam):
    """The recursion of the a2c module docstring, one step at a time."""
    steps, batch = rewards.shape
    adv = np.zeros((steps, batch))
    for b in range(batch):
        nxt = 0.0
        for t in reversed(range(steps)):
            delta = rewards[t, b] + gamma * (1.0 - terminations[t, b]) * next_values[t, b] - values[t, b]
            nxt = delta + gamma * lam * (1.0 - dones[t, b]) * nxt
            adv[t, b] = nxt
    return adv, adv + values


@pytest.mark.parametrize("lam", [1.0, 0.9, 0.0])
def test_advantages_scan_equals_python_loop(lam):
    rng = np.random.default_rng(0)
    steps, batch = 7, 5
    rewards = rng.normal(size=(steps, batch)).astype(np.float32)
    values = rng.normal(size=(steps, batch)).astype(np.float32)
    next_values = rng.normal(size=(steps, batch)).astype(np.float32)
    dones = (rng.random((steps, batch)) < 0.3).astype(np.float32)
    truncations = dones * (rng.random((steps, batch)) < 0.5)  # some episode ends are time limits
    terminations = dones * (1.0 - truncations)
    assert truncations.sum() > 0 and terminations.sum() > 0
    adv, targets = a2c.compute_advantages(
        jnp.asarray(rewards),
        jnp.asarray(values),
        jnp.asarray(next_values),
        jnp.asarray(terminations),
        jnp.asarray(dones),
        discount=0.97,
        gae_lambda=lam,
    )
    ref_adv, ref_targets = _python_advantages(rewards, values, next_values, terminations, dones, 0.97, lam)
    np.testing.assert_allclose(np.asarray(adv), ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(targets), ref_targets, rtol=1e-5, atol=1e-5)


def test_nstep_targets_bootstrap_truncation_not_termination():
    """lambda = 1, one env, 4 steps: truncated at t=1 (bootstrap V(s'_1)), terminated at t=3 (no bootstrap)."""
    g = 0.5
    r = jnp.array([[1.0], [2.0], [3.0], [4.0]])
    v = jnp.array([[10.0], [20.0], [30.0], [40.0]])
    nv = jnp.array([[20.0], [99.0], [40.0], [77.0]])  # V(s'_t): s'_0 = s_1; s'_1 is the real last obs of episode 1
    done = jnp.array([[0.0], [1.0], [0.0], [1.0]])
    term = jnp.array([[0.0], [0.0], [0.0], [1.0]])
    _, targets = a2c.compute_advantages(r, v, nv, term, done, discount=g, gae_lambda=1.0)
    expected = [1.0 + g * (2.0 + g * 99.0), 2.0 + g * 99.0, 3.0 + g * 4.0, 4.0]
    np.testing.assert_allclose(np.asarray(targets)[:, 0], expected, rtol=1e-6)


def test_advantages_reject_mismatched_shapes():
    x = jnp.zeros((3, 2))
    with pytest.raises(ValueError, match=r"\[T, B\]"):
        a2c.compute_advantages(x, x, jnp.zeros((3, 3)), x, x, discount=0.9, gae_lambda=0.9)


def test_loss_matches_hand_computed_case():
    """Two samples of a categorical policy, every term written out by hand."""
    logits = jnp.array([[[0.0, 0.0], [math.log(3.0), 0.0]]])  # [T=1, B=2, 2]: probs (.5, .5) and (.75, .25)
    output = NetworkOutput(dist=Categorical(logits=logits), value=jnp.array([[0.5, 0.5]]))
    actions = jnp.array([[1, 0]], jnp.int32)
    advantages = jnp.array([[2.0, -1.0]])
    targets = jnp.array([[1.0, 0.0]])
    cfg = a2c.A2CConfig(value_coef=0.25, entropy_coef=0.1)
    terms = a2c.loss_terms(output, actions, advantages, targets, jax.random.PRNGKey(0), cfg)
    policy = -(2.0 * math.log(0.5) + (-1.0) * math.log(0.75)) / 2
    value = 0.5 * (0.5**2 + 0.5**2) / 2
    entropy = (math.log(2.0) - (0.75 * math.log(0.75) + 0.25 * math.log(0.25))) / 2
    np.testing.assert_allclose(float(terms.policy), policy, rtol=1e-6)
    np.testing.assert_allclose(float(terms.value), value, rtol=1e-6)
    np.testing.assert_allclose(float(terms.entropy), entropy, rtol=1e-6)
    np.testing.assert_allclose(float(terms.total), policy + 0.25 * value - 0.1 * entropy, rtol=1e-6)


def test_gaussian_log_probs():
    mean, log_std = jnp.array([[0.3, -0.2]]), jnp.array([[-0.5, 0.1]])
    u = jnp.array([[1.2, -0.7]])
    std = np.exp(np.asarray(log_std))
    normal = np.sum(-0.5 * ((np.asarray(u) - np.asarray(mean)) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi))
    clipped = ClippedGaussian(mean=mean, log_std=log_std)
    np.testing.assert_allclose(float(clipped.log_prob(u)[0]), normal, rtol=1e-6)
    tanh = TanhGaussian(mean=mean, log_std=log_std)
    jacobian = np.sum(np.log(1.0 - np.tanh(np.asarray(u)) ** 2))
    np.testing.assert_allclose(float(tanh.log_prob(u)[0]), normal - jacobian, rtol=1e-5)
    assert np.isfinite(float(tanh.log_prob(jnp.array([[30.0, -30.0]]))[0]))  # saturated tanh stays finite
    action, raw = tanh.sample(jax.random.PRNGKey(1))
    np.testing.assert_allclose(np.asarray(action), np.tanh(np.asarray(raw)), rtol=1e-6)
    assert np.all(np.abs(np.asarray(clipped.sample(jax.random.PRNGKey(1))[0])) <= 1.0)


def test_running_stats_match_numpy():
    rng = np.random.default_rng(3)
    batches = [rng.normal(2.0, 3.0, size=(n, 4)).astype(np.float32) for n in (5, 17, 1, 40)]
    stats = a2c.init_stats((4,))
    for b in batches:
        stats = a2c.update_stats(stats, jnp.asarray(b))
    data = np.concatenate(batches)
    np.testing.assert_allclose(np.asarray(stats.mean), data.mean(0), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(stats.m2) / float(stats.count), data.var(0), rtol=1e-4)
    z = a2c.normalize(stats, jnp.asarray(data), clip=100.0)
    np.testing.assert_allclose(np.asarray(z).std(0), 1.0, rtol=1e-3)


@pytest.mark.jit  # eager flax convolutions are slow on a CPU
def test_network_shapes_and_torso_checks():
    key = jax.random.PRNGKey(0)
    net = networks.make_network(NetworkConfig(), obs_shape=(29,), action_size=8, num_actions=None)
    params = jax.jit(net.init)(key, jnp.zeros((29,)))
    out = jax.jit(net.apply)(params, jnp.zeros((3, 4, 29)))
    assert isinstance(out.dist, TanhGaussian) and out.dist.mean.shape == (3, 4, 8) and out.value.shape == (3, 4)
    conv = networks.make_network(NetworkConfig(), obs_shape=(84, 84, 3), action_size=5, num_actions=5)
    params = jax.jit(conv.init)(key, jnp.zeros((84, 84, 3), jnp.uint8))
    out = jax.jit(conv.apply)(params, jnp.zeros((2, 84, 84, 3), jnp.uint8))
    assert isinstance(out.dist, Categorical) and out.dist.logits.shape == (2, 5) and out.value.shape == (2,)
    assert out.dist.sample(key)[0].dtype == jnp.int32
    shapes = jax.tree.map(jnp.shape, params["params"])
    assert shapes["A3CTorso_0"]["Conv_0"]["kernel"] == (8, 8, 3, 16)
    assert shapes["A3CTorso_0"]["Conv_1"]["kernel"] == (4, 4, 16, 32)
    assert shapes["A3CTorso_0"]["Dense_0"]["kernel"] == (9 * 9 * 32, 256)
    with pytest.raises(ValueError, match="network.torso"):
        networks.make_network(NetworkConfig(torso="mlp"), obs_shape=(84, 84, 3), action_size=5, num_actions=5)
    with pytest.raises(ValueError, match="network.policy_hidden_sizes"):
        NetworkConfig(policy_hidden_sizes=(0,)).validate()


@pytest.mark.jit  # eager flax convolutions are slow on a CPU
def test_space_to_depth_conv_torso_is_the_same_model():
    """`NetworkConfig.space_to_depth`: the A3C torso's convs (biases included) as stride-1 convs of pixel blocks: the
    same parameters (names, shapes, init), outputs and gradients, on one frame and on a stack of 4; a policy saved
    under one setting starts a run under the other, and the resolved configs a stage's key covers leave it out."""
    from sgd_jax.pipeline import stages
    from sgd_jax.train.policy import Policy, check_compatible

    rng = np.random.default_rng(0)
    for channels in (3, 12):
        frames = jnp.asarray(rng.integers(0, 256, (2, 84, 84, channels)), jnp.uint8)
        plain, blocks = (
            networks.make_network(NetworkConfig(space_to_depth=on), obs_shape=(84, 84, channels), action_size=5,
                                  num_actions=5)
            for on in (False, True)
        )  # fmt: skip
        params = jax.jit(plain.init)(jax.random.PRNGKey(1), frames[0])
        same = jax.tree.map(np.array_equal, params, jax.jit(blocks.init)(jax.random.PRNGKey(1), frames[0]))
        assert all(jax.tree.leaves(same)) and "bias" in params["params"]["A3CTorso_0"]["Conv_0"]
        params = jax.tree.map(lambda x: x + 0.01 * jnp.sign(x + 0.5), params)  # non-zero biases
        a, b = jax.jit(plain.apply)(params, frames), jax.jit(blocks.apply)(params, frames)
        np.testing.assert_allclose(np.asarray(b.dist.logits), np.asarray(a.dist.logits), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(np.asarray(b.value), np.asarray(a.value), rtol=1e-5, atol=1e-5)

        def grads(net, params=params, frames=frames):
            return jax.jit(jax.grad(lambda p: jnp.sum(net.apply(p, frames).value ** 2)))(params)

        for ga, gb in zip(jax.tree.leaves(grads(plain)), jax.tree.leaves(grads(blocks)), strict=True):
            # float32 sums in another order: a ReLU input within rounding of 0 may switch, so to the leaf's scale
            scale = float(np.abs(np.asarray(ga)).max())
            np.testing.assert_allclose(np.asarray(gb), np.asarray(ga), rtol=1e-4, atol=1e-3 * scale)
    assert networks.uses_space_to_depth(None) == (jax.default_backend() != "cpu")
    pixels = {"obs_type": "pixels"}
    cfg = train.make_config("ball_maze", "sparse", "tiny", env=pixels, network={"space_to_depth": False})
    saved = train.make_config("ball_maze", "sparse", "tiny", env=pixels, network={"space_to_depth": True})
    env = train.make_env(cfg.task, cfg.env)
    check_compatible(Policy(cfg=saved, params=None, obs_stats=None, meta={}), cfg, env, "saved")  # no error
    resolved = stages._resolved("bc", {"task": "ball_maze", "preset": "tiny", "network": {"space_to_depth": True}})
    assert "space_to_depth" not in resolved["network"] and "torso" in resolved["network"]
    assert train.ADDED_SETTINGS["train.network.space_to_depth"] is None


@pytest.mark.jit
def test_trivial_env_learns_within_tiny_budget():
    """point_mass, sparse reward, the tiny preset's sizes: the success rate (= sparse return) rises."""
    cfg = train.make_config("point_mass", "sparse", "tiny", train={"updates_per_chunk": 10})
    fns, reward_params = train.build(cfg)
    state = fns.init(jax.random.PRNGKey(0))
    success = []
    for _ in range(12):
        state, metrics = fns.chunk(state, reward_params)
        line = train.summarise_chunk(state, jax.device_get(metrics))
        success.append(line["success_rate"] or 0.0)
    first, last = np.mean(success[:3]), np.mean(success[-3:])
    assert last > first + 0.3, success
    assert last > 0.8, success


@pytest.mark.jit
def test_rollout_next_obs_is_the_real_last_observation():
    """Time limit 4 on a 5-step unroll: every env truncates at t=3 (success needs >= 7 steps) and restarts."""
    cfg = train.make_config("point_mass", "dense", "tiny", env={"episode_length": 4})
    fns, _ = train.build(cfg)
    state = jax.tree.map(lambda x: x[0], fns.init(jax.random.PRNGKey(0)))  # one seed
    _, tr, ends = jax.device_get(fns.rollout(state, jax.random.PRNGKey(1)))
    assert tr.obs.shape == (5, 8, 2) and tr.action.shape == (5, 8, 2)
    done, trunc = tr.done > 0, tr.truncation > 0
    assert done[3].all() and trunc[3].all() and not done[[0, 1, 2, 4]].any()
    np.testing.assert_array_equal(tr.next_obs[:3], tr.obs[1:4])  # mid-episode: s'_t is s_{t+1}
    start = np.linalg.norm(tr.obs[4], axis=-1)
    np.testing.assert_allclose(start, cfg_start_radius(), rtol=1e-5)  # s_4 is a fresh start ...
    reached = tr.info["distance"][3]  # the distance the env reported for the position it really reached
    np.testing.assert_allclose(np.linalg.norm(tr.next_obs[3], axis=-1), reached, rtol=1e-5)  # ... s'_3 is that one
    assert not np.allclose(tr.next_obs[3], tr.obs[4])
    np.testing.assert_array_equal(ends.length[3], np.full(8, 4))


def cfg_start_radius() -> float:
    return PointMassConfig().start_radius


def _small_net(obs_dim):
    """An MLP actor-critic of 8 hidden units on `[obs_dim]` states, one action, and its parameters."""
    net = networks.make_network(
        NetworkConfig(policy_hidden_sizes=(8,), value_hidden_sizes=(8,)),
        obs_shape=(obs_dim,),
        action_size=1,
        num_actions=None,
    )
    return net, net.init(jax.random.PRNGKey(0), jnp.zeros((obs_dim,)))


def _random_batch(rng, obs):
    """An unroll `[T, B]` on `obs` with random actions and rewards and no episode end."""
    T, B = obs.shape[:2]
    return a2c.Batch(
        obs=obs, next_obs=obs + 1.0, raw_action=jnp.asarray(rng.normal(size=(T, B, 1)), jnp.float32),
        reward=jnp.asarray(rng.normal(size=(T, B)), jnp.float32), termination=jnp.zeros((T, B)), done=jnp.zeros((T, B)),
    )  # fmt: skip


@pytest.mark.parametrize("mode", ["refit", "auto", "freeze"])
def test_update_refits_or_freezes_the_observation_statistics(mode):
    """`obs_stats="freeze"` keeps the statistics a run starts with (a clone's) while the gradient step still runs;
    "refit" and "auto" (what `update` alone reads as refit) add the batch."""
    rng = np.random.default_rng(0)
    T, B, D = 3, 4, 2
    net, params = _small_net(D)
    cfg = a2c.A2CConfig(obs_stats=mode)
    first = rng.normal(size=(10, D)).astype(np.float32)
    start = a2c.update_stats(a2c.init_stats((D,)), jnp.asarray(first))
    optimizer = a2c.make_optimizer(cfg)
    learned = a2c.Learned(params=params, opt_state=optimizer.init(params), obs_stats=start)
    obs = jnp.asarray(rng.normal(5.0, 2.0, size=(T, B, D)), jnp.float32)
    batch = _random_batch(rng, obs)
    new, _ = a2c.update(learned, batch, jax.random.PRNGKey(1), network=net, optimizer=optimizer, cfg=cfg)
    if mode == "freeze":
        for a, b in zip(jax.tree.leaves(new.obs_stats), jax.tree.leaves(start), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    else:
        seen = np.concatenate([first, np.asarray(obs).reshape(-1, D)])
        assert float(new.obs_stats.count) == seen.shape[0]
        np.testing.assert_allclose(np.asarray(new.obs_stats.mean), seen.mean(0), rtol=1e-5)
    pairs = zip(jax.tree.leaves(new.params), jax.tree.leaves(params), strict=True)
    assert any(not np.array_equal(np.asarray(a), np.asarray(b)) for a, b in pairs)  # the gradient step ran either way


def _labelled(params, label):
    labels = jax.tree.leaves(networks.param_labels(params))
    return [leaf for leaf, lab in zip(jax.tree.leaves(params), labels, strict=True) if lab == label]


@pytest.mark.jit  # the conv torso's forward, jitted: seconds instead of tens
@pytest.mark.parametrize("kind", ["mlp_gaussian", "mlp_categorical", "conv"])
def test_param_labels_split_what_only_the_value_reads(kind):
    """Moving every "value" leaf leaves the policy as it was; with MLPs, moving every "policy" leaf leaves the
    value as it was."""
    obs_shape, num_actions = ((36, 36, 3), 5) if kind == "conv" else ((4,), 5 if kind == "mlp_categorical" else None)
    net = networks.make_network(
        NetworkConfig(policy_hidden_sizes=(8,), value_hidden_sizes=(8,)),
        obs_shape=obs_shape,
        action_size=2,
        num_actions=num_actions,
    )
    params = net.init(jax.random.PRNGKey(0), jnp.zeros(obs_shape, jnp.uint8 if kind == "conv" else jnp.float32))
    obs = jax.random.uniform(jax.random.PRNGKey(1), (3, *obs_shape), minval=0, maxval=255 if kind == "conv" else 1)
    labels = networks.param_labels(params)
    assert set(jax.tree.leaves(labels)) == {"policy", "value"}

    def moved(label):
        return jax.tree.map(lambda p, lab: p + 0.5 if lab == label else p, params, labels)

    def policy_out(out):
        return out.dist.logits if num_actions else jnp.concatenate([out.dist.mean, out.dist.log_std], -1)

    apply = jax.jit(net.apply)
    base = apply(params, obs)
    after_policy, after_value = apply(moved("policy"), obs), apply(moved("value"), obs)
    if kind == "conv":  # the torso both heads read is the policy's: frozen with it during a warm-up
        assert set(jax.tree.leaves(labels["params"]["A3CTorso_0"])) == {"policy"}
    else:
        np.testing.assert_array_equal(after_policy.value, base.value)
    np.testing.assert_array_equal(policy_out(after_value), policy_out(base))
    assert not np.array_equal(policy_out(after_policy), policy_out(base))
    assert not np.array_equal(after_value.value, base.value)


def test_after_updates_drops_the_first_updates_then_starts_fresh():
    inner = optax.adam(0.1)
    opt = a2c.step.after_updates(inner, 3)
    params = {"w": jnp.array([1.0, -2.0])}
    state = opt.init(params)
    rng = np.random.default_rng(0)
    for _ in range(3):
        upd, state = opt.update({"w": jnp.asarray(rng.normal(size=2), jnp.float32)}, state, params)
        np.testing.assert_array_equal(upd["w"], np.zeros(2))
    for a, b in zip(jax.tree.leaves(state.inner), jax.tree.leaves(inner.init(params)), strict=True):
        np.testing.assert_array_equal(a, b)  # the inner state never moved
    g = {"w": jnp.array([0.3, -0.7])}
    upd, state = opt.update(g, state, params)
    fresh, _ = inner.update(g, inner.init(params), params)
    np.testing.assert_array_equal(upd["w"], fresh["w"])  # Adam's first step, bias correction included
    assert int(state.count) == 3  # saturates


@pytest.mark.jit  # three updates, jitted once
def test_value_warmup_moves_only_the_critic_for_its_updates():
    T, B, D = 3, 4, 2
    rng = np.random.default_rng(0)
    net, params = _small_net(D)
    cfg = a2c.A2CConfig(value_warmup_updates=2, learning_rate=1e-2)
    optimizer = a2c.make_optimizer(cfg)
    learned = a2c.Learned(params=params, opt_state=optimizer.init(params), obs_stats=a2c.init_stats((D,)))
    batch = _random_batch(rng, jnp.asarray(rng.normal(size=(T, B, D)), jnp.float32))
    history = [learned.params]
    step = jax.jit(functools.partial(a2c.update, network=net, optimizer=optimizer, cfg=cfg))
    for i in range(3):
        learned, _ = step(learned, batch, jax.random.PRNGKey(i))
        history.append(learned.params)
    for i in (1, 2):  # the warm-up: the policy as it started, the value moving
        for a, b in zip(_labelled(history[i], "policy"), _labelled(params, "policy"), strict=True):
            np.testing.assert_array_equal(a, b)
        assert any(
            not np.array_equal(a, b)
            for a, b in zip(_labelled(history[i], "value"), _labelled(history[i - 1], "value"), strict=True)
        )
    assert any(
        not np.array_equal(a, b)
        for a, b in zip(_labelled(history[3], "policy"), _labelled(params, "policy"), strict=True)
    )
    with pytest.raises(ValueError, match="a2c.value_warmup_updates must be >= 0"):
        a2c.A2CConfig(value_warmup_updates=-1).validate()
