"""Sub-goal discovery (the paper's Algorithm 1): train pi_phi on equipartition labels, then alternate learning and DTW.

The classifier pi_phi(g | s) (:class:`SubgoalNet`) maps a state to ``n_g`` sub-goal logits. Algorithm 1:

1. initial labels: equipartition of each trajectory (``eq:initgoal``, :func:`equipartition`);
2. learning step: minimise ``ce_weight * CE + casl_weight * CASL`` (``eq:cent`` and W-TALC's co-activity similarity
   loss, :func:`cross_entropy`, :func:`casl`) with Adam on minibatches of whole trajectories;
3. inference step: relabel the whole set by order-constrained DTW of the predicted p.m.f.s (:func:`relabel`, through
   :func:`sgd_jax.subgoals.dtw.align_batch`);
4. repeat 2-3 until the fraction of labels that changed is below ``epsilon`` or ``max_rounds`` relabellings ran.

Schedule (the authors' code, REFERENCE.md): batches of 10 trajectories, Adam 1e-4 with L2 weight decay 5e-4, the first
relabelling after 8k iterations and then every 4k; parameters and optimiser state carry across rounds. After the last
relabelling (converged, or the 23rd at 96k) ``final_iterations`` (4k) more iterations train on the final labels, so
the paper preset ends at the authors' 100k iterations at most.

Weight decay follows PyTorch's ``Adam(weight_decay=...)``: ``wd * param`` is added to the gradient *before* Adam's
moments (``optax.chain(optax.add_decayed_weights(wd), optax.adam(lr))``), i.e. L2 regularisation, not AdamW's
decoupled decay.

One training loop: :func:`make_learner` returns a :class:`sgd_jax.loop.Learner` (see :mod:`.learner`).
With ``--obs pixels`` (ball_maze) pi_phi and u_psi see the frames the pixel env shows at the set's states, rendered on
the device from the stored states minibatch by minibatch and chunk by chunk in the relabelling
(:mod:`sgd_jax.data.observations`; ``SubgoalData.obs_fn``), and model.json records it (``obs``). Otherwise
observations are the states (or images) as stored in the trajectory set, standardised per feature by the set's mean
and standard deviation when ``SubgoalConfig.standardize`` is set (the ``default`` preset sets it, and ``bias``;
states only; the statistics are saved with the model). Whoever evaluates pi_phi elsewhere (the shaped rewards) must
feed the raw states and apply the model's statistics (:func:`standardize`), as
:mod:`sgd_jax.methods.subgoal_rewards` does.

The modules, bottom-up (each imports only those below it; an import-linter contract checks it):

- :mod:`.config` (:class:`SubgoalConfig`, :data:`PRESETS`), :mod:`.dtw` (the order-constrained DTW),
  :mod:`.scores` (NMI, best-match accuracy, monotonicity), :mod:`.plots` (the sub-goal maps, ``fig:visualization``);
- :mod:`.training` (the optimiser and host-loop chunks both learners use), :mod:`.networks` (the bias-free torsos,
  pi_phi);
- :mod:`.losses` (equipartition, CE, CASL), :mod:`.state` (the run's pytrees, :func:`prepare_data`);
- :mod:`.inference` (the inference step: :func:`relabel`), :mod:`.svdd` (Deep SVDD, the out-of-set utility u_psi);
- :mod:`.learner` (:func:`make_learner`), :mod:`.model_io` (:func:`save_model`, :func:`load_model`);
- :mod:`.outputs` (what a run writes once it ends);
- :mod:`.discover` (:func:`discover`: one set to one model directory, what the CLI and the pipeline run.

The CLI, ``python -m sgd_jax.subgoals``, is :mod:`sgd_jax.cli.subgoals` (run directory, outputs and flags there).

Importing this package does nothing.
"""

from sgd_jax.subgoals import dtw, svdd
from sgd_jax.subgoals.config import PRESETS, SubgoalConfig
from sgd_jax.subgoals.discover import discover
from sgd_jax.subgoals.inference import relabel
from sgd_jax.subgoals.learner import history_records, init_state, make_learner, make_optimizer, train_chunk
from sgd_jax.subgoals.losses import casl, cross_entropy, equipartition, loss_fn
from sgd_jax.subgoals.model_io import MODEL_FILE, MODEL_META, SubgoalModel, load_model, save_model
from sgd_jax.subgoals.networks import (
    ConvTorso,
    MLPTorso,
    SubgoalNet,
    is_image,
    make_network,
    normalized_gaussian,
    predict_logits,
    standardize,
)
from sgd_jax.subgoals.outputs import write_outputs
from sgd_jax.subgoals.plots import plot_subgoals
from sgd_jax.subgoals.scores import best_match_accuracy, monotonicity, nmi, purity, score_subgoals
from sgd_jax.subgoals.state import RelabelHistory, SubgoalData, SubgoalState, obs_statistics, prepare_data
from sgd_jax.subgoals.training import host_loop_chunk, l2_adam, uses_host_loop

__all__ = [
    "MODEL_FILE",
    "MODEL_META",
    "PRESETS",
    "ConvTorso",
    "MLPTorso",
    "RelabelHistory",
    "SubgoalConfig",
    "SubgoalData",
    "SubgoalModel",
    "SubgoalNet",
    "SubgoalState",
    "best_match_accuracy",
    "casl",
    "cross_entropy",
    "dtw",
    "equipartition",
    "history_records",
    "host_loop_chunk",
    "init_state",
    "is_image",
    "l2_adam",
    "load_model",
    "loss_fn",
    "make_learner",
    "make_network",
    "make_optimizer",
    "monotonicity",
    "nmi",
    "obs_statistics",
    "normalized_gaussian",
    "plot_subgoals",
    "predict_logits",
    "prepare_data",
    "purity",
    "relabel",
    "save_model",
    "score_subgoals",
    "standardize",
    "svdd",
    "train_chunk",
    "uses_host_loop",
    "write_outputs",
    "discover",
]
