"""Tests of sgd_jax.subgoals: equipartition, CE and CASL against NumPy references, discovery on synthetic paths, and
the CLI (sgd_jax.cli.subgoals, `python -m sgd_jax.subgoals`).

The NumPy references (a double loop over pairs for CASL) are defined here and used only here. Training tests are
jit-marked and share one small synthetic set; the whole file runs in well under a minute on 2 CPU cores.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sgd_jax import data as tj
from sgd_jax import subgoals as sg
from sgd_jax.cli import subgoals as cli
from sgd_jax.data import synthetic

# ----------------------------------------------------------------------------------------------------------
# References (NumPy, loops)


def _paper_equipartition(n: int, n_g: int) -> np.ndarray:
    """eq:initgoal literally: g_t = j (1-based) for floor((j-1) n / n_g) < t <= floor(j n / n_g); 0-based out."""
    out = np.full(n, -1)
    for j in range(1, n_g + 1):
        for t in range(1, n + 1):
            if math.floor((j - 1) * n / n_g) < t <= math.floor(j * n / n_g):
                out[t - 1] = j - 1
    return out


def _np_casl(x: np.ndarray, logits: np.ndarray, lengths: np.ndarray, margin: float = 0.5) -> float:
    """CASL as REFERENCE.md states it: per trajectory on its real steps, a double loop over pairs i <= j."""
    b, _, n_g = logits.shape
    hf, lf = [], []
    for i in range(b):
        xi, ai = x[i, : lengths[i]].astype(np.float64), logits[i, : lengths[i]].astype(np.float64)
        att = np.exp(ai - ai.max(0)) / np.exp(ai - ai.max(0)).sum(0)  # softmax over time, per sub-goal
        hf.append(xi.T @ att)
        lf.append(xi.T @ (1 - att) / lengths[i])

    def dist(u: np.ndarray, v: np.ndarray) -> np.ndarray:  # 1 - cos per column
        return 1 - (u * v).sum(0) / (np.linalg.norm(u, axis=0) * np.linalg.norm(v, axis=0))

    total = 0.0
    for i in range(b):
        for j in range(i, b):
            d_hh = dist(hf[i], hf[j])
            total += np.sum(0.5 * np.maximum(0, d_hh - dist(hf[i], lf[j]) + margin))
            total += np.sum(0.5 * np.maximum(0, d_hh - dist(hf[j], lf[i]) + margin))
    return total / (b * (b - 1) / 2 * n_g)


def _np_ce(logits: np.ndarray, labels: np.ndarray, lengths: np.ndarray) -> float:
    per = []
    for i in range(logits.shape[0]):
        a = logits[i, : lengths[i]].astype(np.float64)
        logp = a - a.max(1, keepdims=True) - np.log(np.exp(a - a.max(1, keepdims=True)).sum(1, keepdims=True))
        per.append(-np.mean(logp[np.arange(lengths[i]), labels[i, : lengths[i]]]))
    return float(np.mean(per))


# ----------------------------------------------------------------------------------------------------------
# Equipartition (eq:initgoal)


EQUI = jax.jit(sg.equipartition, static_argnums=2)  # n_goals traced: one compile for every size
SIZES = np.arange(1, 40)


@pytest.mark.jit
def test_equipartition_is_eq_initgoal_exactly():
    table = {g: np.asarray(EQUI(SIZES, g, 42)) for g in range(1, 40)}
    for n, g in [(int(size), g) for size in SIZES for g in range(1, int(size) + 1)]:
        labels = table[g][n - 1]
        np.testing.assert_array_equal(labels[:n], _paper_equipartition(n, g), err_msg=f"n={n}, n_g={g}")
        assert (labels[n:] == -1).all()
        assert labels[0] == 0 and labels[n - 1] == g - 1 and set(labels[:n]) == set(range(g))
        assert (np.diff(labels[:n]) >= 0).all() and (np.diff(labels[:n]) <= 1).all()


@pytest.mark.jit
def test_equipartition_differs_from_the_common_floor_rule():
    differs = []
    for g in range(1, 40):
        table = np.asarray(EQUI(SIZES, g, 42))
        for n in range(g, 40):
            floor_rule = (np.arange(n) * g) // n  # floor(t0 * n_g / n), t0 = 0..n-1
            if not np.array_equal(table[n - 1, :n], floor_rule):
                differs.append((n, g))
    assert (5, 2) in differs  # eq:initgoal: [0, 0, 1, 1, 1]; the floor rule: [0, 0, 0, 1, 1]
    np.testing.assert_array_equal(np.asarray(EQUI(np.array([5]), 2, 5))[0], [0, 0, 1, 1, 1])
    assert len(differs) > 100


# ----------------------------------------------------------------------------------------------------------
# Losses


def _batch(seed: int = 0, b: int = 5, t: int = 12, d: int = 7, g: int = 4):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(g, t + 1, size=b)
    lengths[0] = t
    x = np.abs(rng.normal(size=(b, t, d))).astype(np.float32)  # ReLU features are non-negative
    logits = rng.normal(size=(b, t, g)).astype(np.float32) * 2
    labels = rng.integers(0, g, size=(b, t)).astype(np.int32)
    mask = np.arange(t)[None] < lengths[:, None]
    return x, logits, labels, mask, lengths


@pytest.mark.jit
def test_casl_equals_numpy_double_loop_and_ignores_padding():
    casl = jax.jit(sg.casl)
    for seed in range(3):
        x, logits, _, mask, lengths = _batch(seed)
        got = float(casl(x, logits, mask))
        np.testing.assert_allclose(got, _np_casl(x, logits, lengths), rtol=2e-5, atol=1e-6)
        # garbage on the padded steps changes nothing (attention and 1 - attention both exclude them)
        x2, logits2 = x.copy(), logits.copy()
        x2[~mask], logits2[~mask] = 1e3, 50.0
        np.testing.assert_allclose(float(casl(x2, logits2, mask)), got, rtol=1e-6, atol=1e-7)
    # i = j is included: a batch of two identical trajectories still has its diagonal terms
    x, logits, _, mask, lengths = _batch(7, b=2)
    x[1], logits[1], mask[1], lengths[1] = x[0], logits[0], mask[0], lengths[0]
    np.testing.assert_allclose(float(casl(x, logits, mask)), _np_casl(x, logits, lengths), rtol=2e-5, atol=1e-6)


@pytest.mark.jit
def test_cross_entropy_averages_over_time_then_batch():
    x, logits, labels, mask, lengths = _batch(1)
    got = float(jax.jit(sg.cross_entropy)(logits, np.where(mask, labels, -1), mask))
    np.testing.assert_allclose(got, _np_ce(logits, labels, lengths), rtol=1e-5)


@pytest.mark.jit
def test_loss_fn_is_half_ce_plus_half_casl_with_finite_gradients():
    cfg = sg.SubgoalConfig.preset("tiny", n_goals=4)
    net = sg.make_network(cfg, (3,))
    obs = jax.random.normal(jax.random.PRNGKey(0), (5, 12, 3))
    params = jax.jit(net.init)(jax.random.PRNGKey(1), obs[0])
    _, _, labels, mask, _ = _batch(2)
    (loss, m), grads = jax.jit(jax.value_and_grad(sg.loss_fn, has_aux=True), static_argnums=(1, 5))(
        params, net, obs, labels, mask, cfg
    )
    np.testing.assert_allclose(float(loss), 0.5 * float(m["ce"]) + 0.5 * float(m["casl"]), rtol=1e-6)
    assert all(np.isfinite(g).all() for g in jax.tree.leaves(grads))


@pytest.mark.jit
def test_networks_are_bias_free_with_the_authors_shapes():
    mlp = sg.SubgoalNet(15)
    params = jax.jit(mlp.init)(jax.random.PRNGKey(0), jnp.zeros((29,)))
    flat = {jax.tree_util.keystr(p): leaf.shape for p, leaf in jax.tree_util.tree_flatten_with_path(params)[0]}
    assert all(k.endswith("['kernel']") for k in flat)  # kernels only: no biases
    assert sorted(flat.values()) == sorted([(29, 200), (200, 200), (200, 128), (128, 15)])
    norms = np.linalg.norm(np.asarray(params["params"]["MLPTorso_0"]["Dense_0"]["kernel"]), axis=0)
    np.testing.assert_allclose(norms, math.sqrt(2.0), rtol=1e-5)  # normalised Gaussian rows times the ReLU gain
    conv = sg.SubgoalNet(4, conv=True)
    logits, feats = jax.eval_shape(conv.init_with_output, jax.random.PRNGKey(0), jnp.zeros((2, 84, 84, 3)))[0]
    assert logits.shape == (2, 4) and feats.shape == (2, 256)
    # the env's uint8 frames and the trajectory set's float32 copies (unscaled, [0, 255]) are the same input
    frame = jax.random.randint(jax.random.PRNGKey(2), (84, 84, 3), 0, 256).astype(jnp.uint8)
    cp = jax.jit(conv.init)(jax.random.PRNGKey(0), frame)
    apply = jax.jit(conv.apply)
    np.testing.assert_allclose(
        np.asarray(apply(cp, frame)[0]), np.asarray(apply(cp, frame.astype(jnp.float32))[0]), rtol=1e-6
    )
    cparams = jax.eval_shape(conv.init, jax.random.PRNGKey(0), jnp.zeros((84, 84, 3)))
    shapes = sorted(leaf.shape for leaf in jax.tree.leaves(cparams))
    assert shapes == sorted([(8, 8, 3, 16), (4, 4, 16, 32), (2592, 256), (256, 4)])


def _numpy_strided_conv(x: np.ndarray, kernel: np.ndarray, stride: int) -> np.ndarray:
    """The VALID convolution ``[N, H, W, C] * [k, k, C, F]`` at ``stride``, as loops over the output pixels."""
    n, h, w, _ = x.shape
    k = kernel.shape[0]
    oh, ow = (h - k) // stride + 1, (w - k) // stride + 1
    out = np.zeros((n, oh, ow, kernel.shape[3]))
    for i in range(oh):
        for j in range(ow):
            patch = x[:, i * stride : i * stride + k, j * stride : j * stride + k, :]
            out[:, i, j] = np.einsum("nabc,abcf->nf", patch, kernel)
    return out


def test_space_to_depth_is_the_same_convolution_and_the_same_model():
    from sgd_jax.subgoals import networks

    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, (2, 20, 24, 3)).astype(np.float32)
    for k, s in ((8, 4), (4, 2)):
        kernel = rng.normal(size=(k, k, 3, 5)).astype(np.float32)
        got = np.asarray(networks.space_to_depth_conv(jnp.asarray(x), jnp.asarray(kernel), s))
        np.testing.assert_allclose(got, _numpy_strided_conv(x.astype(np.float64), kernel, s), rtol=1e-4, atol=1e-4)
    assert not networks.space_to_depth_applies((21, 20), 8, 4) and not networks.space_to_depth_applies((20, 20), 3, 3)
    with pytest.raises(ValueError, match="space-to-depth"):
        networks.space_to_depth_conv(jnp.zeros((1, 21, 20, 3)), jnp.zeros((8, 8, 3, 4)), 4)
    # the torso: same parameter names, shapes and init, the same outputs and gradients (20 x 20: both layers apply)
    frames = jnp.asarray(rng.integers(0, 256, (3, 20, 20, 3)), jnp.float32)
    plain, blocks = sg.SubgoalNet(4, conv=True, conv_fc=8), sg.SubgoalNet(4, conv=True, conv_fc=8, space_to_depth=True)
    params = plain.init(jax.random.PRNGKey(0), frames)
    same = jax.tree.map(np.array_equal, params, blocks.init(jax.random.PRNGKey(0), frames))
    assert all(jax.tree.leaves(same))
    for a, b in zip(plain.apply(params, frames), blocks.apply(params, frames), strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-5, atol=1e-6)

    def grads(net):
        return jax.grad(lambda p: jnp.sum(net.apply(p, frames)[0] ** 2))(params)

    for a, b in zip(jax.tree.leaves(grads(plain)), jax.tree.leaves(grads(blocks)), strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-4, atol=1e-6)
    cfg = sg.SubgoalConfig(n_goals=4, space_to_depth=True)
    assert sg.make_network(cfg, (84, 84, 3)).space_to_depth
    on_by_default = jax.default_backend() != "cpu"  # None: on but on the CPU
    assert sg.make_network(sg.SubgoalConfig(n_goals=4), (84, 84, 3)).space_to_depth == on_by_default
    assert networks.uses_space_to_depth(None) == on_by_default
    # sizes where only the first layer takes the blocks (40, 64: 9x9, 15x15 after it) or only the second (21: 4x4)
    for size in (40, 64, 21):
        img = jnp.asarray(rng.integers(0, 256, (2, size, size, 3)), jnp.float32)
        net_a, net_b = (
            sg.SubgoalNet(4, conv=True, conv_fc=8),
            sg.SubgoalNet(4, conv=True, conv_fc=8, space_to_depth=True),
        )
        pa, pb = net_a.init(jax.random.PRNGKey(1), img), net_b.init(jax.random.PRNGKey(1), img)
        assert all(jax.tree.leaves(jax.tree.map(np.array_equal, pa, pb)))  # the same names, shapes and values
        np.testing.assert_allclose(
            np.asarray(net_b.apply(pa, img)[0]), np.asarray(net_a.apply(pa, img)[0]), rtol=1e-5, atol=1e-6
        )
    from sgd_jax.subgoals import svdd

    assert svdd.make_network(svdd.SVDDConfig(space_to_depth=True), (84, 84, 3)).space_to_depth


def test_optimizer_is_pytorch_adam_with_l2_weight_decay():
    cfg = sg.SubgoalConfig(learning_rate=0.1, weight_decay=0.5)
    opt = sg.make_optimizer(cfg)
    p = {"w": jnp.array([2.0])}
    g = {"w": jnp.array([0.0])}
    upd, _ = opt.update(g, opt.init(p), p)
    # coupled L2: the gradient becomes 0 + 0.5 * 2 = 1, Adam's first step is -lr * sign = -0.1 (AdamW would give
    # -lr * wd * p = -0.1 from the decay alone plus 0 from Adam, the same here, so also check the scale-free moment:)
    np.testing.assert_allclose(np.asarray(upd["w"]), [-0.1], rtol=1e-5)
    upd2, _ = opt.update({"w": jnp.array([-1.0])}, opt.init(p), p)  # 0.5 * 2 - 1 = 0: Adam sees a zero gradient
    np.testing.assert_allclose(np.asarray(upd2["w"]), [0.0], atol=1e-6)


def test_config_validation_and_schedule():
    cfg = sg.SubgoalConfig.preset("paper")
    assert cfg.max_iterations == 100_000 and cfg.relabel_iteration(22) == 96_000
    assert (cfg.batch_size, cfg.learning_rate, cfg.weight_decay, cfg.n_goals) == (10, 1e-4, 5e-4, 15)
    with pytest.raises(ValueError, match="divide"):
        sg.SubgoalConfig(iterations_per_chunk=3000)
    with pytest.raises(ValueError, match="batch_size"):
        sg.SubgoalConfig(batch_size=1)
    with pytest.raises(ValueError, match="unknown preset"):
        sg.SubgoalConfig.preset("huge")


# ----------------------------------------------------------------------------------------------------------
# Scores


def test_scores_on_known_labellings():
    truth = np.repeat(np.arange(4), 5)
    perm = np.array([2, 0, 3, 1])[truth]
    assert sg.nmi(perm, truth) == pytest.approx(1.0) and sg.best_match_accuracy(perm, truth) == 1.0
    assert sg.nmi(np.zeros(20), truth) == pytest.approx(0.0)
    assert sg.best_match_accuracy(np.zeros(20), truth) == 0.25 and sg.purity(np.zeros(20), truth) == 0.25
    fine = np.arange(20) % 10  # 10 clusters of 2, neither inside one truth class
    assert sg.purity(fine, truth) == 0.5 and sg.best_match_accuracy(fine, truth) == pytest.approx(4 / 20)
    fine = np.repeat(np.arange(10), 2)  # 10 clusters of 2, each inside one of 5 classes of 4
    truth4 = np.repeat(np.arange(5), 4)
    assert sg.purity(fine, truth4) == 1.0 and sg.best_match_accuracy(fine, truth4) == pytest.approx(10 / 20)
    pred = np.array([[0, 1, 1, 2, 1, 3], [0, 0, 0, 0, 0, 0]])
    mask = np.array([[1, 1, 1, 1, 1, 1], [1, 1, 1, 0, 0, 0]], bool)
    m = sg.monotonicity(pred, mask)
    assert m["nondecreasing"] == pytest.approx(6 / 7) and m["spearman_defined"] == 1
    assert 0.5 < m["spearman"] < 1.0


# ----------------------------------------------------------------------------------------------------------
# Bad inputs


def _tiny_set(lengths=(8, 9, 10), obs=None) -> tj.TrajectorySet:
    rng = np.random.default_rng(0)
    trajs = [
        {"obs": rng.normal(size=(t, 3)).astype(np.float32), "action": np.zeros((t, 0), np.float32)} for t in lengths
    ]
    return tj.TrajectorySet.from_list(trajs, task="toy")


def test_prepare_data_rejects_bad_sets():
    cfg = sg.SubgoalConfig.preset("tiny", n_goals=9, batch_size=2)
    with pytest.raises(ValueError, match=r"n_goals = 9 .* trajectory 0's length 8"):
        sg.prepare_data(_tiny_set(), cfg)
    ok = _tiny_set()
    bad_obs = ok.fields["obs"].copy()
    bad_obs[12, 1] = np.nan  # trajectory 1, step 4
    bad = tj.TrajectorySet(fields={**ok.fields, "obs": bad_obs}, lengths=ok.lengths, task="toy")
    with pytest.raises(ValueError, match="non-finite .* trajectory 1 at step 4"):
        sg.prepare_data(bad, sg.SubgoalConfig.preset("tiny", n_goals=3, batch_size=2))
    empty = tj.TrajectorySet(fields={"obs": np.zeros((0, 3), np.float32)}, lengths=np.zeros(0), task="toy")
    with pytest.raises(ValueError, match="empty trajectory set"):
        sg.prepare_data(empty, cfg)
    with pytest.raises(ValueError, match="fewer than batch_size"):
        sg.prepare_data(ok, sg.SubgoalConfig.preset("tiny", n_goals=3, batch_size=4))
    with pytest.raises(ValueError, match="do not fit"):
        sg.make_network(cfg, (4, 4))


def _cli(args, capsys) -> tuple[int, str, str]:
    rc = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_bad_inputs_fail_cleanly_and_write_nothing(tmp_path, capsys):
    good = tmp_path / "good"
    tj.save(_tiny_set(), good)
    run = tmp_path / "run"
    rc, _, err = _cli(["--trajectories", good, "--n-goals", 9, "--run-dir", run, "--preset", "tiny"], capsys)
    assert rc == 2 and "n_goals = 9" in err and "trajectory 0" in err and not run.exists()
    # NaN states: the file is edited behind the format's back; load names the file and the problem
    nan_set = tmp_path / "nan"
    shutil.copytree(good, nan_set)
    obs = np.load(nan_set / "obs.npy")
    obs[3, 0] = np.nan
    np.save(nan_set / "obs.npy", obs)
    rc, _, err = _cli(["--trajectories", nan_set, "--n-goals", 3, "--run-dir", run, "--preset", "tiny"], capsys)
    assert rc == 2 and "NaN" in err and "obs.npy" in err and not run.exists()
    # an empty set
    empty = tmp_path / "empty"
    shutil.copytree(good, empty)
    np.save(empty / "lengths.npy", np.zeros(0, np.int64))
    np.save(empty / "obs.npy", np.zeros((0, 3), np.float32))
    np.save(empty / "action.npy", np.zeros((0, 0), np.float32))
    meta = json.loads((empty / "meta.json").read_text())
    (empty / "meta.json").write_text(json.dumps({**meta, "num_trajectories": 0}))
    rc, _, err = _cli(["--trajectories", empty, "--n-goals", 3, "--run-dir", run, "--preset", "tiny"], capsys)
    assert rc == 2 and "empty" in err and not run.exists()
    rc, _, err = _cli(["--trajectories", tmp_path / "nowhere", "--n-goals", 3, "--run-dir", run], capsys)
    assert rc == 2 and "no such directory" in err and not run.exists()


@pytest.mark.jit
def test_outputs_skip_the_plot_without_xy(tmp_path, capsys):
    tset = _tiny_set(lengths=(5, 6))
    cfg = sg.SubgoalConfig.preset("tiny", n_goals=3, batch_size=2)
    data = sg.prepare_data(tset, cfg)
    state = sg.make_learner(data, cfg).init(jax.random.PRNGKey(0))
    scores = sg.write_outputs(tmp_path, tset, data, state, cfg)
    assert "no 'xy' field" in capsys.readouterr().err and scores["plot"] is None
    assert not (tmp_path / "subgoals.png").exists()
    labels = np.load(tmp_path / "labels.npy")
    np.testing.assert_array_equal(labels, [0, 1, 1, 2, 2, 0, 0, 1, 1, 2, 2])  # equipartition, concatenated
    assert json.loads((tmp_path / "history.json").read_text())["history"] == []


# ----------------------------------------------------------------------------------------------------------
# Training (jit)

SYNTH = synthetic.PathConfig(n_trajectories=30, mean_length=60)


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("synth") / "set"
    tj.save(synthetic.paths(SYNTH, seed=0), path)
    return path


@pytest.mark.jit
def test_cli_discovers_the_regions_where_equipartition_does_not(synth_dir, tmp_path, capsys):
    run = tmp_path / "run"
    rc, out, _ = _cli(
        ["--trajectories", synth_dir, "--n-goals", 5, "--run-dir", run, "--preset", "tiny", "--quiet"], capsys
    )
    assert rc == 0
    tset = tj.load(synth_dir, require=("obs",))
    truth = tset.fields["region"]
    labels = np.load(run / "labels.npy")
    eq = np.asarray(sg.equipartition(tset.lengths, 5, int(tset.lengths.max())))
    eq = eq[np.arange(eq.shape[1])[None] < tset.lengths[:, None]]
    acc, acc_eq = float(np.mean(labels == truth)), float(np.mean(eq == truth))
    assert acc >= 0.9, acc
    assert acc_eq < 0.8, acc_eq
    # the history: relabelled until the labels stopped changing, then final_iterations more
    history = json.loads((run / "history.json").read_text())
    rounds = history["history"]
    assert history["converged"] and 2 <= len(rounds) < 8
    assert rounds[-1]["changed"] < 0.01 and rounds[0]["changed"] > rounds[-1]["changed"]
    assert [r["iteration"] for r in rounds] == [400 + 200 * i for i in range(len(rounds))]
    assert history["iterations"] == rounds[-1]["iteration"] + 200
    scores = json.loads((run / "scores.json").read_text())
    assert scores["truth_field"] == "region" and scores["labels_vs_truth"]["nmi"] > 0.8
    assert scores["classifier_monotonicity"]["nondecreasing"] > 0.9
    assert (run / "subgoals.png").stat().st_size > 10_000
    printed = json.loads(out)
    assert printed["scores"]["labels_vs_truth"]["best_match_accuracy"] == pytest.approx(acc, abs=1e-6)
    # the saved model predicts what the run predicted, and the loop wrote its files
    model = sg.load_model(run)
    assert model.obs_shape == (3,) and model.cfg == sg.SubgoalConfig.preset("tiny") and model.delta > 0
    logits = sg.predict_logits(model.params, sg.make_network(model.cfg, (3,)), sg.prepare_data(tset, model.cfg).obs)
    mask = np.arange(logits.shape[1])[None] < tset.lengths[:, None]
    np.testing.assert_array_equal(np.asarray(jnp.argmax(logits, -1))[mask], np.load(run / "predictions.npy"))
    lines = [json.loads(s) for s in (run / "metrics.jsonl").read_text().splitlines()]
    assert lines[-1]["units"] == history["iterations"] and "labels_changed" in lines[3]
    assert (run / "svdd" / "metrics.jsonl").exists()
    # a second run into the same directory is refused (resume it instead), writing nothing new
    rc, _, err = _cli(["--trajectories", synth_dir, "--n-goals", 5, "--run-dir", run, "--preset", "tiny"], capsys)
    assert rc == 2 and "already holds a run" in err
    # a run recorded before `space_to_depth` existed (config.json without it) still resumes: finished, it is done
    for path, section in ((run / "config.json", "subgoals"), (run / "svdd" / "config.json", "svdd")):
        recorded = json.loads(path.read_text())
        del recorded[section]["space_to_depth"]
        path.write_text(json.dumps(recorded))
    argv = ["--trajectories", synth_dir, "--n-goals", 5, "--run-dir", run, "--preset", "tiny", "--resume"]
    rc, _, err = _cli(argv, capsys)
    assert rc == 0, err


@pytest.fixture(scope="module")
def small(synth_dir):
    """A 12-trajectory set and a 100-iteration schedule (relabels at 40, 60, 80), one learner: compiled once."""
    tset = tj.load(synth_dir, require=("obs",)).subset(range(12))
    cfg = sg.SubgoalConfig.preset(
        "tiny",
        first_relabel=40,
        relabel_every=20,
        final_iterations=20,
        iterations_per_chunk=20,
        max_rounds=3,
        epsilon=0.0,
    )
    data = sg.prepare_data(tset, cfg)
    return data, cfg, sg.make_learner(data, cfg)


def _leaves_equal(a, b) -> None:
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.jit
def test_learner_is_deterministic_and_compiles_once(small, caplog):
    data, cfg, learner = small

    def go():
        state = learner.init(jax.random.PRNGKey(3))
        while not learner.should_stop(state, {}):
            state, metrics = learner.chunk(state)
            state, _ = learner.on_chunk(state, jax.device_get(metrics))
        return state

    a = go()
    with jax.log_compiles(True), caplog.at_level("DEBUG"):
        b = go()  # same shapes and types: nothing recompiles (a weak type in the carry would)
    assert not [r for r in caplog.records if "ompil" in r.getMessage()], [r.getMessage() for r in caplog.records]
    assert int(a.step) == 100 and int(a.rounds) == 3 and bool(a.done) and int(a.stop_at) == 100
    np.testing.assert_array_equal(np.asarray(a.history.iteration), [40, 60, 80])
    _leaves_equal(a, b)
    # a chunk as a host loop of jitted steps (the CPU conv-net path) does the same iterations with the same keys
    host = sg.make_learner(data, dataclasses.replace(cfg, host_loop=True))
    s0 = learner.init(jax.random.PRNGKey(0))
    (c, mc), (d, md) = learner.chunk(s0), host.chunk(s0)
    np.testing.assert_array_equal(np.asarray(c.key), np.asarray(d.key))
    for x, y in zip(jax.tree.leaves((c.params, mc)), jax.tree.leaves((d.params, md)), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)


@pytest.mark.jit
def test_loop_resumes_exactly_and_a_finished_run_trains_no_further(small, tmp_path):
    from sgd_jax import loop

    _, cfg, learner = small
    kw = {"config": {"subgoals": dataclasses.asdict(cfg)}, "seed": 1, "progress": False}
    whole = loop.run(learner, run_dir=tmp_path / "whole", total_units=1000, **kw)
    assert whole.stopped_early and whole.units == 100
    loop.run(learner, run_dir=tmp_path / "cut", total_units=60, **kw)  # killed after the first relabelling
    resumed = loop.run(learner, run_dir=tmp_path / "cut", total_units=1000, resume=True, **kw)
    _leaves_equal(resumed.state, whole.state)
    again = loop.run(learner, run_dir=tmp_path / "cut", total_units=1000, resume=True, **kw)
    _leaves_equal(again.state, whole.state)
