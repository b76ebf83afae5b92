"""Tests of the sub-goal classifier's input handling: ``SubgoalConfig.bias`` and ``standardize``.

Why they exist: a bias-free ReLU MLP is positively homogeneous, so its argmax is the same along every ray from the
origin and it cannot tell concentric rings apart (ball_maze's board is centred on the origin). With ``bias`` it
can; ``standardize`` feeds it ``(s - mean) / std`` with the set's statistics, saved with the model and applied by
the shaped reward. Checked here against NumPy: the statistics, the standardised inputs, the saved model, and the
reward's potential on raw states equal to the run's own predictions. Runs in well under a minute on 2 CPU cores.
"""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sgd_jax import subgoals as sg
from sgd_jax.data import TrajectorySet
from sgd_jax.methods import subgoal_rewards

N_RINGS = 4


def rings_set(n: int = 24, length: int = 48, seed: int = 0) -> TrajectorySet:
    """Trajectories spiralling from radius 4 in to radius 0.5 around the origin, states ``[x, y]`` only (like the
    ball on its board); ``ring`` (0 outermost .. 3 innermost) is the true sub-goal, in visiting order."""
    rng = np.random.default_rng(seed)
    trajs = []
    for _ in range(n):
        t = rng.integers(length // 2, length + 1)
        s = np.sort(rng.uniform(0.0, 1.0, t))
        s[0], s[-1] = 0.0, 1.0
        radius = 4.0 - 3.5 * s
        angle = rng.uniform(0, 2 * np.pi) + rng.normal(0, 1.5) * s
        xy = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
        ring = np.minimum((s * N_RINGS).astype(np.int32), N_RINGS - 1)
        obs = xy.astype(np.float32)
        trajs.append({"obs": obs, "xy": obs, "ring": ring, "action": np.zeros((t, 0), np.float32)})
    return TrajectorySet.from_list(trajs, task="rings")


def test_bias_free_mlp_is_homogeneous_and_bias_breaks_it():
    """The cause: without biases f(c s) = c f(s) (c > 0), so argmax is constant along rays; biases break it."""
    obs = jnp.asarray(np.random.default_rng(0).normal(size=(64, 2)), jnp.float32)
    for bias in (False, True):
        cfg = sg.SubgoalConfig.preset("tiny", n_goals=N_RINGS, bias=bias)
        net = sg.make_network(cfg, (2,))
        params = net.init(jax.random.PRNGKey(0), obs[:1])
        if bias:  # zero-initialised: give the biases values, as training would
            params = jax.tree.map(lambda p: p + 0.3 if p.ndim == 1 else p, params)
        # c = 4, a power of two: scaling by it is exact in float32, so homogeneity holds bit for bit on any CPU
        near, far = net.apply(params, obs)[0], net.apply(params, 4.0 * obs)[0]
        if not bias:
            np.testing.assert_array_equal(np.asarray(far), 4.0 * np.asarray(near))
            assert "bias" not in params["params"]["MLPTorso_0"]["Dense_0"]
        else:
            assert np.mean(np.argmax(far, -1) != np.argmax(near, -1)) > 0.05
            assert params["params"]["MLPTorso_0"]["Dense_0"]["bias"].shape == (cfg.hidden[0],)
    # the conv net stays bias-free whatever `bias` says
    assert not sg.make_network(sg.SubgoalConfig(bias=True), (84, 84, 3)).bias


def test_statistics_and_prepared_inputs_match_numpy():
    tset = rings_set(n=10)
    x = tset.fields["obs"].astype(np.float64)
    mean, std = sg.obs_statistics(tset.fields["obs"])
    np.testing.assert_allclose(np.asarray(mean), x.mean(0), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(np.asarray(std), x.std(0), rtol=1e-5)
    # a constant feature gets std 1 (no division by zero)
    _, std_c = sg.obs_statistics(np.concatenate([x, np.full((len(x), 1), 2.5)], axis=1))
    assert float(std_c[-1]) == 1.0
    cfg = sg.SubgoalConfig.preset("tiny", n_goals=N_RINGS, batch_size=2, standardize=True)
    data = sg.prepare_data(tset, cfg)
    mask = np.asarray(data.mask)
    np.testing.assert_allclose(np.asarray(data.obs)[mask], (x - x.mean(0)) / x.std(0), rtol=1e-4, atol=1e-5)
    assert np.all(np.asarray(data.obs)[~mask] == 0.0)
    raw = sg.prepare_data(tset, dataclasses.replace(cfg, standardize=False))
    assert raw.obs_mean is None and raw.obs_std is None
    np.testing.assert_array_equal(np.asarray(raw.obs)[mask], tset.fields["obs"])
    assert sg.standardize(raw.obs, None, None) is raw.obs


@pytest.mark.jit
def test_standardised_model_round_trips_and_the_reward_applies_its_statistics(tmp_path):
    tset = rings_set()
    cfg = sg.SubgoalConfig.preset("tiny", n_goals=N_RINGS, standardize=True, bias=True)
    out = sg.discover(tset, tmp_path / "run", cfg, None, preset="tiny", iterations=600, progress=False)
    scores = json.loads((tmp_path / "run" / "scores.json").read_text())
    assert scores["truth_field"] == "ring"
    assert scores["classifier_vs_truth"] == out["scores"]["classifier_vs_truth"]
    assert scores["labels_monotonicity"]["nondecreasing"] == 1.0  # DTW labels are monotone by construction
    model = sg.load_model(tmp_path / "run")
    x = tset.fields["obs"].astype(np.float64)
    np.testing.assert_allclose(model.obs_mean, x.mean(0), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(model.obs_std, x.std(0), rtol=1e-5)
    assert model.cfg == cfg
    # the shaped reward's potential on *raw* states is the run's own argmax pi_phi (predictions.npy) ...
    rp = subgoal_rewards.reward_params_of(model)
    assert set(rp) == {"classifier", "obs_norm"}
    potential = jax.jit(subgoal_rewards.make_potential(model.cfg, model.obs_shape))
    phi = np.asarray(potential(rp, jnp.asarray(tset.fields["obs"])))
    np.testing.assert_array_equal(phi.astype(np.int32), np.load(tmp_path / "run" / "predictions.npy"))
    # ... and equals the network applied to the inputs standardised in NumPy
    z = ((x - model.obs_mean) / model.obs_std).astype(np.float32)
    logits = sg.make_network(model.cfg, (2,)).apply(model.params, z)[0]
    np.testing.assert_array_equal(phi, np.argmax(np.asarray(logits), -1).astype(np.float32))
    # without the statistics the potential differs: they are needed
    assert np.mean(np.asarray(potential({"classifier": rp["classifier"]}, jnp.asarray(x, jnp.float32))) != phi) > 0


def test_old_models_load_as_raw_and_a_model_missing_its_statistics_is_refused(tmp_path):
    for name in ("old", "bad", "shape", "half"):
        (tmp_path / name).mkdir()
    cfg = sg.SubgoalConfig.preset("tiny", n_goals=3, hidden=(8,))
    params = sg.make_network(cfg, (2,)).init(jax.random.PRNGKey(0), jnp.zeros((1, 2)))
    sg.save_model(tmp_path / "old", sg.SubgoalModel(cfg=cfg, obs_shape=(2,), params=params))
    meta = json.loads((tmp_path / "old" / "model.json").read_text())
    for field in ("bias", "standardize"):  # a model.json written before these fields existed
        del meta["subgoals"][field]
    (tmp_path / "old" / "model.json").write_text(json.dumps(meta))
    old = sg.load_model(tmp_path / "old")
    assert old.obs_mean is None and old.obs_std is None and not old.cfg.standardize
    assert set(subgoal_rewards.reward_params_of(old)) == {"classifier"}
    std_cfg = dataclasses.replace(cfg, standardize=True)
    sg.save_model(tmp_path / "bad", sg.SubgoalModel(cfg=std_cfg, obs_shape=(2,), params=params))
    with pytest.raises(ValueError, match="no obs_norm"):
        sg.load_model(tmp_path / "bad")
    stats = np.zeros(3, np.float32)  # the wrong shape for [x, y]
    sg.save_model(tmp_path / "shape", sg.SubgoalModel(std_cfg, (2,), params, obs_mean=stats, obs_std=stats + 1))
    with pytest.raises(ValueError, match="obs_norm parameters do not match"):
        sg.load_model(tmp_path / "shape")
    with pytest.raises(ValueError, match="go together"):
        sg.save_model(tmp_path / "half", sg.SubgoalModel(std_cfg, (2,), params, obs_mean=stats[:2]))
