"""The evaluation report folder: report.md, results.json, folds/fold_NN.json and PNG plots.

    OUT/report.md             tables shaped like the paper's Tables 1-3, ours beside the paper's, semantic
                              accuracy, diversity, the fresh-seed test set, per-fold details, the plots
    OUT/results.json          every number of the report (pooled and per-fold metrics, captions, grades,
                              timings, elbow curve, config)
    OUT/folds/fold_NN.json    each FoldResult in full (attention maps, segmentation, histories)
    OUT/elbow.png             K-means inertia against k on fold 0's training frames, with the chosen k
    OUT/timeline.png          one test episode: joints and base twist, K-means classes, BPE chunks
    OUT/attention_implicit.png, OUT/attention_hybrid.png   attention of the generated words over the input
    OUT/training_curves.png   training and validation loss per epoch, every fold, per variant

Every file is written atomically (temporary sibling, then os.replace). Plots use matplotlib's Agg backend.

    python -m robocap_captioner.report OUT [--dataset DIR]

re-renders report.md, results.json and the plots of an evaluation folder from its folds/*.json (no training).
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from robocap_captioner.experiment import (
    ElbowResult,
    ExperimentConfig,
    FoldResult,
    PooledResult,
    pool_results,
    read_experiment_config,
)
from robocap_msgs_py.config import to_dict
from robocap_msgs_py.files import atomic_save_figure, atomic_write_bytes, atomic_write_json

RESULTS_FORMAT: Final[str] = "robocap-eval-results/1"

PAPER_BLEU: Final[dict[str, tuple[float, float, float]]] = {
    "vanilla": (0.1, 0.0, 0.0),
    "explicit": (18.0, 11.7, 8.4),
    "implicit": (21.4, 14.7, 10.4),
    "hybrid": (23.4, 16.2, 11.7),
}
"""Paper, Table 1: BLEU-2, 3, 4 (best-reference protocol)."""
PAPER_GRADES: Final[dict[str, tuple[float, float, float, float, float, float]]] = {
    "vanilla": (0.0, 0.0, 0.0, 0.0, 100.0, 0.0),
    "explicit": (10.6, 17.2, 37.2, 28.3, 6.7, 65.0),
    "implicit": (3.9, 5.0, 35.0, 56.1, 0.0, 43.9),
    "hybrid": (7.2, 8.9, 33.3, 43.9, 6.7, 49.4),
}
"""Paper, Table 2: human grades a, b, c, d, e and a-c (%)."""


# ----------------------------------------------------------------------------------------------------------
# Plots


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_elbow(elbow: ElbowResult, k_used: int, path: Path) -> None:
    """Inertia against k, the kneedle's choice and the k the folds used."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.plot(elbow.ks, elbow.inertias, "o-", ms=3, label="K-means inertia")
    ax.axvline(elbow.chosen_k, color="tab:red", ls="--", label=f"elbow (kneedle) k = {elbow.chosen_k}")
    if k_used != elbow.chosen_k:
        ax.axvline(k_used, color="tab:green", ls=":", label=f"k used by the folds = {k_used}")
    ax.set_xlabel("k (number of K-means classes)")
    ax.set_ylabel("sum of squared distances")
    ax.set_title(f"Elbow curve on fold {elbow.fold}'s training frames")
    ax.legend()
    atomic_save_figure(fig, path)


def plot_timeline(episode: Any, segmentation: Mapping[str, Sequence[int]], title: str, path: Path) -> None:
    """Joints and twist of one episode, its K-means class per frame and its BPE chunks."""
    plt = _pyplot()
    rec = episode.recording
    t = np.asarray(rec.times) - float(rec.times[0])
    ids = np.asarray(segmentation["cluster_ids"])
    lengths = list(segmentation["token_lengths"])
    tokens = list(segmentation["tokens"])
    fig, axes = plt.subplots(3, 1, figsize=(10, 6.5), sharex=True,
                             gridspec_kw={"height_ratios": [2.2, 1.4, 0.9]})
    for j in range(rec.joints.shape[1]):
        axes[0].plot(t, rec.joints[:, j], lw=1)
    for j, name in enumerate(("vx", "vy", "wz")):
        axes[0].plot(t, rec.twist[:, j], lw=1.4, ls="--", label=f"twist {name}")
    axes[0].set_ylabel("joints (solid)\ntwist (dashed)")
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    cmap = plt.get_cmap("tab20")
    axes[1].scatter(t, ids, c=[cmap(int(i) % 20) for i in ids], s=14)
    axes[1].set_ylabel("K-means class")
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.3
    start = 0
    for n, (tok, length) in enumerate(zip(tokens, lengths, strict=True)):
        x0 = t[start] - period / 2
        axes[2].broken_barh([(x0, length * period)], (0, 1), facecolors=cmap(n % 20), edgecolor="k", lw=0.5)
        if length * period > 0.9:
            axes[2].text(x0 + length * period / 2, 0.5, str(tok), ha="center", va="center", fontsize=6)
        start += length
    axes[2].set_yticks([])
    axes[2].set_ylabel("BPE chunks")
    axes[2].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    atomic_save_figure(fig, path)


def plot_attention(attention: Sequence[Sequence[float]], caption: str, x_label: str, title: str, path: Path) -> None:
    """Heatmap of attention weights: one row per generated token, one column per encoder step."""
    plt = _pyplot()
    a = np.asarray(attention, dtype=np.float64)
    words = caption.split()
    rows = [*words, "<eos>"][: a.shape[0]]
    fig, ax = plt.subplots(figsize=(max(6.0, min(14.0, a.shape[1] * 0.12 + 2)), 0.3 * len(rows) + 1.6))
    im = ax.imshow(a, aspect="auto", cmap="viridis", interpolation="nearest")
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels(rows, fontsize=8)
    ax.set_xlabel(x_label)
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.03)
    atomic_save_figure(fig, path)


def plot_training_curves(folds: Sequence[FoldResult], variants: Sequence[str], path: Path) -> None:
    """Training (dashed) and validation (solid) loss per epoch of every fold, one panel per variant."""
    plt = _pyplot()
    n = len(variants)
    cols = min(2, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.5 * cols, 3.3 * rows), squeeze=False, sharey=True)
    cmap = plt.get_cmap("tab10")
    for i, v in enumerate(variants):
        ax = axes[i // cols][i % cols]
        for fr in folds:
            h = fr.variants[v].history
            epochs = np.arange(1, len(h["train_loss"]) + 1)
            c = cmap(fr.fold % 10)
            ax.plot(epochs, h["train_loss"], ls="--", lw=0.8, color=c)
            ax.plot(epochs, h["val_loss"], lw=1.0, color=c)
            ax.plot([h["best_epoch"]], [h["best_val_loss"]], "o", ms=3, color=c)
        ax.set_title(v)
        ax.set_xlabel("epoch")
        ax.set_ylabel("cross entropy / token")
        ax.grid(alpha=0.3)
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].axis("off")
    fig.suptitle("training (dashed) and validation (solid) loss; dot: kept epoch", fontsize=10)
    fig.tight_layout()
    atomic_save_figure(fig, path)


# ----------------------------------------------------------------------------------------------------------
# Markdown


def _f(value: Any, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{float(value):.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _example_episodes(dataset: Any, pooled: Mapping[str, PooledResult], per_kind: int = 1) -> list[int]:
    """A few tested episodes, one per action kind, in index order."""
    first = next(iter(pooled.values()))
    chosen: list[int] = []
    seen: dict[str, int] = {}
    for i in sorted(first.episodes):
        kind = dataset.episodes[i].ground_truth.kind.value
        if seen.get(kind, 0) < per_kind:
            seen[kind] = seen.get(kind, 0) + 1
            chosen.append(i)
    return chosen


def _truth_text(truth: Sequence[Any]) -> str:
    kind, obj, place = truth
    return f"{kind}({obj or '-'}, {place})"


def best_variant(pooled: Mapping[str, PooledResult]) -> str:
    """The variant with the most fully correct captions (ties: paper-protocol BLEU-4)."""
    def key(v: str) -> tuple[float, float]:
        m = pooled[v].metrics
        return (float(m["fully_correct"]), float(m["paper_bleu4"]))

    return max(pooled, key=key)


def render_markdown(*, dataset: Any, config: ExperimentConfig, folds: Sequence[FoldResult],
                    pooled: Mapping[str, PooledResult], elbow: ElbowResult | None, fresh: Mapping[str, Any] | None,
                    fresh_dataset: Any, timing: Mapping[str, float], plots: Sequence[tuple[str, str]],
                    slot_rows: Mapping[str, PooledResult] | None = None) -> str:
    slot_rows = dict(slot_rows or {})
    variants = list(pooled)
    rows_order = [*slot_rows, *variants]
    allp: dict[str, PooledResult] = {**slot_rows, **pooled}
    n_tested = len(next(iter(pooled.values())).episodes)
    enc, cap, tr = config.encoder, config.captioner, config.train
    k_used = folds[0].k if folds else enc.kmeans.k
    f0 = folds[0]
    split = f"{len(f0.train)}/{len(f0.validation)}/{len(f0.test)}"
    lines = ["# robocap offline evaluation", ""]
    lines += [
        f"Dataset `{dataset.path}`: {len(dataset.episodes)} episodes, generator seed {dataset.manifest.seed}, "
        f"{sum(ep.frames for ep in dataset.episodes)} frames. Protocol: {config.folds.n_folds}-fold "
        f"cross-validation (stratified {split} train/validation/test, fold seed {config.folds.fold_seed}; "
        f"{len(folds)} fold(s) run, "
        f"{n_tested} test episodes pooled, each tested once); every fold fits its own frame encoder on its training "
        f"episodes only and trains all variants on the same split; beam search {config.decode.beam_size}.",
        "",
        f"**Total wall time: {_f(timing.get('total_s', float('nan')) / 60.0, 1)} min** "
        f"({_f(timing.get('total_s'), 0)} s; cross-validation {_f(timing.get('cross_validation_s'), 0)} s).",
        "",
    ]
    if "reference" in slot_rows:
        ref = slot_rows["reference"].metrics
        lines += ["## Read against the reference row", "",
                  "`reference` is a plain non-neural slot classifier on the same folds (it fits on each fold's training"
                  " and validation episodes, no early stopping needs the latter): hand-made per-episode statistics "
                  "(joints and base twist at 5 points in time and their mean/std/min/max, colour histograms of the "
                  "camera over the episode's thirds), one extremely-randomized tree ensemble per slot and a sentence "
                  "template (`robocap_captioner.slot_classifier`). `slots` and `slots_image` are **beyond the "
                  "paper**: trees for action and place, the object from a grasp signature (narrowest gripper opening "
                  "and what the hand camera sees just before the gripper closes) by the nearest training episode, "
                  "asked only for actions with an object. `slots` reads only what a closed action carries (the 22-d "
                  "standardised frames: joints, twist and the 10-d CAE embedding; here through each fold's own frame "
                  "encoder, fitted on its training episodes), so it also captions live from a model bundle; "
                  "`slots_image` reads the "
                  "camera's colours (offline only). A row `slots:OPTIONS` is `slots` with those `SlotConfig` options"
                  " (`held`: the object from all frames that hold it, by the nearest object centroid; `whiten`: "
                  "compared by the training objects' within-object spread; `odometry`: the base path dead-reckoned "
                  "from the twist; `view`: the frame at its farthest point), chosen on tuning layouts 501-560 "
                  "(docs/results/eval/heldout_layouts), not on the default home's episodes. The four paper variants "
                  "are the reproduction, unchanged.", ""]
        rows = [[v, _f(allp[v].metrics["fully_correct"]), _f(allp[v].metrics["object_accuracy"]),
                 _f(allp[v].metrics["fully_correct"] - ref["fully_correct"])] for v in rows_order]
        lines += _table(["model", "fully correct", "object", "fully correct - reference (points)"], rows)
        lines += [""]
    # Table 1.
    lines += ["## Table 1: BLEU (0-100)", "",
              "*paper protocol*: BLEU-n of each caption against each of its 20 references, best reference kept, "
              "averaged over captions (nltk, smoothing method 1). *corpus*: sacrebleu multi-reference corpus BLEU "
              "over all pooled test captions. *held-out*: the paper protocol against a second, independent "
              "phrasing set (`robocap_captioner.heldout_references`: narrative and headline sentences, other verbs, "
              "the vocabulary's paraphrases) that no model is trained on. The grammar columns measure template "
              "matching (the model learnt the grammar that wrote its references); the paper's 8-12 BLEU-4 came "
              "from references no template wrote, so read them beside the held-out columns, not the grammar ones.",
              ""]
    rows = []
    for v in rows_order:
        m = allp[v].metrics
        p = PAPER_BLEU.get(v)
        rows.append([v, *(_f(m[f"paper_bleu{n}"]) for n in (2, 3, 4)), *(_f(m[f"corpus_bleu{n}"]) for n in (2, 3, 4)),
                     *(_f(m.get(f"heldout_paper_bleu{n}")) for n in (2, 4)),
                     *((_f(x) for x in p) if p else ("", "", ""))])
    lines += _table(["model", "BLEU-2", "BLEU-3", "BLEU-4", "corpus BLEU-2", "corpus BLEU-3", "corpus BLEU-4",
                     "held-out BLEU-2", "held-out BLEU-4", "paper BLEU-2", "paper BLEU-3", "paper BLEU-4"], rows)
    lines += [""]
    # Table 2.
    lines += ["## Table 2: grade distribution (%)", "",
              "Our grades are automatic (`metrics.grade_caption`, parsing the caption against the ground truth): "
              "a exact, b action+object right but place wrong, c action right but object (or looked-at place) "
              "wrong, d fluent but wrong action, e broken. The paper's are 9 human judges on 20 captions.", ""]
    rows = []
    for v in rows_order:
        m = allp[v].metrics
        pg = PAPER_GRADES.get(v)
        rows.append([v, *(_f(m[f"grade_{g}"]) for g in ("a", "b", "c", "d", "e", "a-c")),
                     *((_f(x) for x in pg) if pg else ("",) * 6)])
    lines += _table(["model", "a", "b", "c", "d", "e", "a-c", "paper a", "paper b", "paper c", "paper d", "paper e",
                     "paper a-c"], rows)
    lines += [""]
    # Semantic and diversity.
    lines += ["## Semantic accuracy (%)", "",
              "Slots read back from the generated caption with the grammar's parser. Object accuracy counts the "
              "episodes with an object (not go_to_see); fully correct = action, place and (where there is one) "
              "object all right.", ""]
    rows = []
    for v in rows_order:
        m = allp[v].metrics
        fold_full = [fm["fully_correct"] for fm in allp[v].fold_metrics]
        rows.append([v, _f(m["action_accuracy"]), _f(m["object_accuracy"]), _f(m["place_accuracy"]),
                     _f(m["fully_correct"]), f"{_f(float(np.std(fold_full)) if fold_full else None)}",
                     _f(m["parsed_rate"])])
    lines += _table(["model", "action", "object", "place", "fully correct", "std over folds", "parsed"], rows)
    lines += ["", "## Diversity", "",
              "distinct captions: % of different captions among the generated ones; distinct-n: distinct n-grams / "
              "all n-grams (Li et al. 2016).", ""]
    rows = [[v, _f(allp[v].metrics["distinct_captions"]), _f(allp[v].metrics["distinct_1"]),
             _f(allp[v].metrics["distinct_2"])] for v in rows_order]
    lines += _table(["model", "distinct captions", "distinct-1", "distinct-2"], rows)
    # Table 3.
    lines += ["", "## Table 3: examples", "",
              "One tested episode per action; reference = its first reference caption. Last column: the ground "
              "truth, then each variant's automatic grade.", ""]
    rows = []
    for i in _example_episodes(dataset, pooled):
        ep = dataset.episodes[i]
        gt = ep.ground_truth
        rows.append([f"ep {i}", "reference", ep.captions[0],
                     _truth_text((gt.kind.value, gt.object_name, gt.place))])
        for v in rows_order:
            pr = allp[v]
            j = pr.episodes.index(i)
            rows.append(["", v, pr.captions[j] or "(empty)", pr.grades[j]])
    lines += _table(["episode", "method", "caption", "truth / grade"], rows)
    # Fresh set.
    lines += ["", "## Fresh-seed test set", ""]
    if fresh is None:
        lines += ["Not run (`--no-fresh`).", ""]
    else:
        m = fresh["metrics"]
        lines += [f"Bundle `{fresh['bundle']}` (variant **{fresh['variant']}**) captioned {fresh['num_episodes']} "
                  f"freshly simulated episodes (generator seed {fresh['dataset_seed']}, never seen in training"
                  + (", in-stream segments" if fresh.get("mode") == "stream" else "") + ").", ""]
        lines += _table(["BLEU-2", "BLEU-3", "BLEU-4", "corpus BLEU-4", "action", "object", "place", "fully correct",
                         "a-c"],
                        [[_f(m["paper_bleu2"]), _f(m["paper_bleu3"]), _f(m["paper_bleu4"]), _f(m["corpus_bleu4"]),
                          _f(m["action_accuracy"]), _f(m["object_accuracy"]), _f(m["place_accuracy"]),
                          _f(m["fully_correct"]), _f(m["grade_a-c"])]])
        wrong = [(e, c, t, g) for e, c, t, g in zip(fresh["episodes"], fresh["captions"], fresh["truths"],
                                                    fresh["grades"], strict=True) if g != "a"]
        if wrong:
            lines += ["", "Captions not graded a:", ""]
            lines += _table(["episode", "truth", "caption", "grade"],
                            [[str(e), _truth_text(t), c or "(empty)", g] for e, c, t, g in wrong])
        stream = fresh.get("stream")
        if stream is not None:
            sm = stream["metrics"]
            lines += ["", f"In stream (`--fresh-mode both`): {stream['num_episodes']} segments closed by the live "
                          "segmenter's code in continuous runs (each action starts where the last one left the robot): "
                          f"fully correct {_f(sm['fully_correct'])} % (isolated {_f(m['fully_correct'])} %), action "
                          f"{_f(sm['action_accuracy'])}, object {_f(sm['object_accuracy'])}, place "
                          f"{_f(sm['place_accuracy'])}, corpus BLEU-4 {_f(sm['corpus_bleu4'])}."]
        lines += [""]
    # Per fold.
    lines += ["## Per fold", ""]
    rows = []
    for fr in folds:
        rows.append([str(fr.fold), ",".join(map(str, fr.test)), str(fr.k), str(fr.num_merges),
                     _f(fr.mean_frames_per_episode), _f(fr.mean_tokens_per_episode), _f(fr.segmenter_seconds, 0),
                     *(f"{_f(fr.variants[v].metrics['fully_correct'], 0)} ({fr.variants[v].history['best_epoch']}/"
                       f"{fr.variants[v].history['epochs_run']}, {_f(fr.variants[v].train_seconds, 0)} s)"
                       for v in variants),
                     _f(fr.total_seconds, 0)])
    lines += _table(["fold", "test episodes", "k", "merges", "frames/ep", "tokens/ep", "segmenter s",
                     *(f"{v}: full % (best/run epochs, s)" for v in variants), "fold s"], rows)
    lines += [""]
    if elbow is not None:
        lines += [f"Elbow method on fold {elbow.fold}'s training frames (k = {elbow.ks[0]}..{elbow.ks[-1]}): "
                  f"kneedle choice k = {elbow.chosen_k}; the folds used k = {k_used} "
                  f"({'the elbow choice' if enc.kmeans.k is None else 'fixed by the config; the paper reports 150'})"
                  ".", ""]
    # Plots and notes.
    lines += ["## Plots", ""]
    for file, caption in plots:
        lines += [f"### {caption}", "", f"![{caption}]({file})", ""]
    lines += ["## How these numbers were made", "",
              f"- Frame encoder per fold, on that fold's training episodes only: CAE trained for {enc.cae.epochs} "
              f"epochs on a seeded subsample of at most {enc.cae.max_train_images} training images "
              f"(colour-histogram weight {enc.cae.histogram_weight}); standardizer, K-means (k = {k_used}, "
              f"{enc.kmeans.n_init} restarts) and BPE ({enc.bpe.num_merges} merges) on the training frames.",
              f"- Captioners: {'one' if cap.num_layers == 1 else cap.num_layers}-layer LSTM {cap.hidden_size} units, "
              f"dropout {cap.dropout}, Adam "
              f"{tr.learning_rate}, weight decay {tr.weight_decay}, batch {tr.batch_size}, at most "
              f"{tr.max_epochs} epochs, early stopping on the validation loss (patience {tr.patience}), "
              f"batches of whole actions: {tr.group_references}.",
              "- The references are the simulated crowd's grammar captions and the grades are automatic, so Tables 1 "
              "and 2 are comparable in shape, not in absolute value, to the paper's (Japanese crowd captions, human "
              "judges).", ""]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------------------


def write_report(out: str | os.PathLike[str], *, dataset: Any, config: ExperimentConfig, folds: Sequence[FoldResult],
                 pooled: Mapping[str, PooledResult], elbow: ElbowResult | None, fresh: Mapping[str, Any] | None,
                 fresh_dataset: Any = None, timing: Mapping[str, float] | None = None,
                 slot_rows: Mapping[str, PooledResult] | None = None) -> Path:
    """Write the report folder (see the module docstring); returns the path of report.md.

    `slot_rows`: the non-neural rows on the same folds (`run_fold`'s `slot_variants`, pooled), shown before
    the variants.
    """
    slot_rows = dict(slot_rows or {})
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    timing = dict(timing or {})
    variants = list(pooled)
    if not folds or not variants:
        raise ValueError("folds and pooled: need at least one fold and one variant")
    for fr in folds:
        atomic_write_json(root / "folds" / f"fold_{fr.fold:02d}.json", fr.to_dict(), indent=1)

    plots: list[tuple[str, str]] = []
    k_used = folds[0].k
    if elbow is not None:
        plot_elbow(elbow, k_used, root / "elbow.png")
        plots.append(("elbow.png", f"Elbow curve (fold {elbow.fold} training frames), chosen k"))
    # One test episode of the first fold run, preferably a bring (the longest, most varied action).
    fr0 = folds[0]
    pick = next((j for j, t in enumerate(fr0.truths) if t[0] == "bring"), 0)
    ep = dataset.episodes[fr0.test[pick]]
    truth = _truth_text(fr0.truths[pick])
    plot_timeline(ep, fr0.segmentation[pick], f"episode {ep.index} {truth} (fold {fr0.fold} test): K-means classes "
                  f"(k = {fr0.k}) and BPE chunks ({len(fr0.segmentation[pick]['tokens'])} tokens)",
                  root / "timeline.png")
    plots.append(("timeline.png", f"Timeline of episode {ep.index}: K-means classes and BPE chunks"))
    for v, x_label in (("implicit", "encoder step (frame, 0.3 s)"), ("hybrid", "encoder step (BPE token)")):
        if v in fr0.variants and fr0.variants[v].attention[pick] is not None:
            vr = fr0.variants[v]
            shown = vr.captions[pick] if len(vr.captions[pick]) <= 80 else vr.captions[pick][:77] + "..."
            plot_attention(vr.attention[pick], vr.captions[pick], x_label,  # type: ignore[arg-type]
                           f"{v}: episode {ep.index} {truth} -> \"{shown}\"", root / f"attention_{v}.png")
            plots.append((f"attention_{v}.png", f"Attention map, {v}, episode {ep.index}"))
    plot_training_curves(folds, variants, root / "training_curves.png")
    plots.append(("training_curves.png", "Training curves"))

    best = best_variant(pooled)
    results = {
        "format": RESULTS_FORMAT,
        "config": to_dict(config),
        "k_used": k_used,
        "dataset": {"path": str(dataset.path), "seed": dataset.manifest.seed, "episodes": len(dataset.episodes),
                    "frames": sum(e.frames for e in dataset.episodes)},
        "timing": timing,
        "elbow": None if elbow is None else elbow.to_dict(),
        "best_variant": best,
        "variants": {
            v: {"metrics": p.metrics, "fold_metrics": list(p.fold_metrics), "episodes": list(p.episodes),
                "captions": list(p.captions), "grades": list(p.grades),
                "mean_epochs_run": float(np.mean([fr.variants[v].history["epochs_run"] for fr in folds])),
                "mean_best_epoch": float(np.mean([fr.variants[v].history["best_epoch"] for fr in folds])),
                "mean_train_seconds": float(np.mean([fr.variants[v].train_seconds for fr in folds])),
                "num_parameters": folds[0].variants[v].num_parameters}
            for v, p in pooled.items()},
        "slot_row_order": list(slot_rows),
        "slot_rows": {v: {"metrics": p.metrics, "fold_metrics": list(p.fold_metrics), "episodes": list(p.episodes),
                          "captions": list(p.captions), "grades": list(p.grades)} for v, p in slot_rows.items()},
        "paper": {"bleu": PAPER_BLEU, "grades": PAPER_GRADES},
        "folds": [{"fold": fr.fold, "test": list(fr.test), "validation": list(fr.validation), "k": fr.k,
                   "num_merges": fr.num_merges, "token_vocab_size": fr.token_vocab_size,
                   "word_vocab_size": fr.word_vocab_size, "mean_frames_per_episode": fr.mean_frames_per_episode,
                   "mean_tokens_per_episode": fr.mean_tokens_per_episode, "segmenter_seconds": fr.segmenter_seconds,
                   "total_seconds": fr.total_seconds,
                   "variants": {v: {"metrics": r.metrics, "train_seconds": r.train_seconds,
                                    "epochs_run": r.history["epochs_run"], "best_epoch": r.history["best_epoch"]}
                                for v, r in fr.variants.items()}} for fr in folds],
        "fresh": None if fresh is None else dict(fresh),
        "plots": [p for p, _ in plots],
    }
    atomic_write_json(root / "results.json", results, indent=1)
    md = render_markdown(dataset=dataset, config=config, folds=folds, pooled=pooled, elbow=elbow, fresh=fresh,
                         fresh_dataset=fresh_dataset, timing=timing, plots=plots, slot_rows=slot_rows)
    atomic_write_bytes(root / "report.md", md.encode("utf-8"))
    return root / "report.md"


def rerender(out: str | os.PathLike[str], dataset_path: str | os.PathLike[str] | None = None) -> Path:
    """Rebuild an evaluation folder's report from its folds/*.json and results.json (fresh set, timing)."""
    from robocap_data.dataset import load_dataset

    root = Path(out)
    results = json.loads((root / "results.json").read_text(encoding="utf-8"))
    dataset = load_dataset(dataset_path if dataset_path is not None else results["dataset"]["path"])
    folds = [FoldResult.from_dict(json.loads(p.read_text(encoding="utf-8")))
             for p in sorted((root / "folds").glob("fold_*.json"))]
    if not folds:
        raise ValueError(f"{root / 'folds'}: no fold_*.json files")
    config = read_experiment_config(results["config"])
    pooled = {v: pool_results(dataset, folds, v) for v in config.variants if v in results["variants"]}
    elbow = ElbowResult.from_dict(results["elbow"]) if results.get("elbow") else None
    fresh = results.get("fresh")
    if fresh is not None and "num_episodes" not in fresh:
        fresh = {**fresh, "num_episodes": len(fresh["episodes"])}
    order = results.get("slot_row_order", sorted(results.get("slot_rows", {})))  # JSON objects are key-sorted
    slot_rows = {v: pool_results(dataset, folds, v) for v in order if all(v in fr.slot_variants for fr in folds)}
    return write_report(root, dataset=dataset, config=config, folds=folds,
                        pooled=pooled, elbow=elbow, fresh=fresh, timing=results.get("timing", {}),
                        slot_rows=slot_rows)


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m robocap_captioner.report OUT [--dataset DIR]`: 0 ok, 2 on a bad folder (one error line)."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m robocap_captioner.report", description="Re-render a report.")
    p.add_argument("out", help="evaluation folder (with results.json and folds/)")
    p.add_argument("--dataset", default=None, help="dataset directory (default: the one in results.json)")
    args = p.parse_args(argv)
    try:
        path = rerender(args.out, args.dataset)
    except FileNotFoundError as e:
        print(f"error: out: {e.filename}: missing; run `evaluate --out {args.out}` first", file=sys.stderr)
        return 2
    except (ValueError, KeyError) as e:
        print(f"error: out: {args.out}: {e}; re-run `evaluate --out {args.out}`", file=sys.stderr)
        return 2
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
