"""Held-out layouts (issue 15): train on episodes of some home layouts, test on layouts never seen in training.

    evaluate --heldout-train DIR --heldout-test DIR [--heldout-variants reference,slots,slots:held] [--out DIR]

`slots:held` is `slots` with the `held` object signature (slot_classifier.OBJECT_SIGNATURES), `slots:held+odometry`
also with the dead-reckoned base path among its action and place features (SlotConfig.odometry); `+whiten` compares
object signatures by their within-object Mahalanobis distance (SlotConfig.object_whiten), `+view` adds the frame
at the farthest point of that path (SlotConfig.place_view, needs odometry). Every variant trains
on all episodes of the training dataset (as a learning-curve point of that size does:
`learning_curve.train_and_caption`) and captions every test episode. The test dataset must share no layout seed
with the training one (`robocap_sim.generate_dataset --layout-seeds`; episodes without a layout seed are in the
default home, which counts as one layout). Scores: (a) all test episodes; (b) the test episodes whose (action,
object, place) combination occurs in no training episode ("unseen combinations"), with counts. Writes
OUT/heldout_layouts.json and OUT/heldout_layouts.md.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from robocap_captioner.experiment import ExperimentConfig, reference_tokens, score_captions
from robocap_captioner.experiment.steps import truth_of
from robocap_captioner.slot_classifier import parse_variant
from robocap_data.dataset import Dataset, DatasetEpisode, episodes_sha256
from robocap_data.language.tokens import normalize_caption

HELDOUT_FORMAT: Final[str] = "robocap-heldout-layouts/1"
DEFAULT_HELDOUT_VARIANTS: Final[tuple[str, ...]] = ("reference", "slots")
Combination = tuple[str, str | None, str]
_KEYS: Final[tuple[str, ...]] = ("fully_correct", "action_accuracy", "object_accuracy", "place_accuracy",
                                 "corpus_bleu4", "grade_a-c")


def combination(ep: DatasetEpisode) -> Combination:
    """(action, object, place) of an episode's ground truth."""
    return truth_of(ep)


def layouts_of(dataset: Dataset) -> list[int | None]:
    """The distinct layout seeds of a dataset's episodes, sorted (None: the default home, first)."""
    seeds = {ep.layout_seed for ep in dataset.episodes}
    return sorted(seeds, key=lambda s: -1 if s is None else s)


def split_problem(train: Dataset, test: Dataset) -> str | None:
    """Why the two datasets are no held-out-layout split (a shared layout or generator seed), or None."""
    shared = set(layouts_of(train)) & set(layouts_of(test))
    if shared:
        names = ", ".join("default home" if s is None else str(s)
                          for s in sorted(shared, key=lambda s: -1 if s is None else s))
        return f"shares layout(s) {names} with the training set; generate it with other --layout-seeds"
    if train.manifest.seed is not None and train.manifest.seed == test.manifest.seed:
        return f"has the training set's generator seed {train.manifest.seed}; use another --seed"
    return None


def score_subset(captions: Sequence[str], episodes: Sequence[DatasetEpisode]) -> dict[str, Any]:
    """The figures of `captions` against their episodes (None values for an empty subset), and the count."""
    if not episodes:
        return {"n": 0, **{k: None for k in _KEYS}}
    metrics, grades = score_captions([normalize_caption(c) for c in captions],
                                     [reference_tokens(ep) for ep in episodes], [truth_of(ep) for ep in episodes])
    return {"n": len(episodes), "fully_right": sum(g == "a" for g in grades),
            **{k: round(float(metrics[k]), 2) for k in _KEYS}}


def heldout_evaluation(train: Dataset, test: Dataset, variants: Sequence[str],
                       config: ExperimentConfig | None = None) -> dict[str, Any]:
    """Train `variants` on all of `train`, caption all of `test`; the scores on all test episodes and on those of
    unseen combinations, each test episode's caption, and the split (ValueError if it is none, see
    split_problem)."""
    from robocap_captioner.learning_curve import train_and_caption

    config = config if config is not None else ExperimentConfig()
    problem = split_problem(train, test)
    if problem is not None:
        raise ValueError(f"test set: {problem}")
    seen = {combination(ep) for ep in train.episodes}
    test_eps = list(test.episodes)
    unseen_idx = [i for i, ep in enumerate(test_eps) if combination(ep) not in seen]
    started = time.perf_counter()
    rows: dict[str, Any] = {}
    runs: list[tuple[str, list[str], float]] = []
    for token in variants:
        variant, options = parse_variant(token)
        for _, captions, seconds in train_and_caption(list(train.episodes), test_eps, [variant], config, config.seed,
                                                      options):
            runs.append((token, captions, seconds))
    for variant, captions, seconds in runs:
        _, grades = score_captions([normalize_caption(c) for c in captions],
                                   [reference_tokens(ep) for ep in test_eps], [truth_of(ep) for ep in test_eps])
        rows[variant] = {
            "all": score_subset(captions, test_eps),
            "unseen_combinations": score_subset([captions[i] for i in unseen_idx], [test_eps[i] for i in unseen_idx]),
            "seconds": round(seconds, 1),
            "episodes": [{"episode": ep.episode_id, "layout_seed": ep.layout_seed, "truth": list(combination(ep)),
                          "unseen_combination": i in unseen_idx, "caption": c, "grade": g}
                         for i, (ep, c, g) in enumerate(zip(test_eps, captions, grades, strict=True))],
        }
    return {
        "format": HELDOUT_FORMAT,
        "train": _describe(train), "test": _describe(test),
        "train_combinations": len(seen), "unseen_combination_episodes": len(unseen_idx),
        "experiment_seed": config.seed, "variants": rows,
        "seconds": round(time.perf_counter() - started, 1),
    }


def _shown(path: Path) -> str:
    """The path relative to the working directory when inside it (reports carry no machine's absolute paths)."""
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _describe(ds: Dataset) -> dict[str, Any]:
    return {"dataset": _shown(ds.path), "generator_seed": ds.manifest.seed, "episodes": len(ds.episodes),
            "captions_per_episode": ds.manifest.caption_config.get("captions_per_episode"),
            "layout_seeds": layouts_of(ds), "generator_layout_seeds": ds.manifest.generator.get("layout_seeds"),
            "episodes_sha256": episodes_sha256(ds.manifest)}


def _seed_ranges(seeds: Sequence[int | None]) -> str:
    """'1-40' style text of a sorted seed list (None: 'default home')."""
    out: list[str] = ["default home"] if None in seeds else []
    ints = [s for s in seeds if s is not None]
    i = 0
    while i < len(ints):
        j = i
        while j + 1 < len(ints) and ints[j + 1] == ints[j] + 1:
            j += 1
        out.append(str(ints[i]) if i == j else f"{ints[i]}-{ints[j]}")
        i = j + 1
    return ",".join(out)


def _cell(value: Any, percent: bool = True) -> str:
    if value is None:
        return "-"
    return f"{value:.1f} %" if percent else f"{value:.1f}"


def heldout_markdown(result: dict[str, Any]) -> str:
    """The report section: the split, then per variant the figures on all test episodes and on unseen
    combinations."""
    tr, te = result["train"], result["test"]
    lines = ["# Held-out layouts", "",
             f"Training: `{tr['dataset']}`, generator seed {tr['generator_seed']}, {tr['episodes']} episodes x "
             f"{tr['captions_per_episode']} captions, layout seeds {_seed_ranges(tr['layout_seeds'])} "
             f"({len(tr['layout_seeds'])} layouts used).",
             f"Evaluation: `{te['dataset']}`, generator seed {te['generator_seed']}, {te['episodes']} episodes, layout "
             f"seeds {_seed_ranges(te['layout_seeds'])} ({len(te['layout_seeds'])} layouts, none seen in training).",
             f"Unseen combinations: {result['unseen_combination_episodes']} of {te['episodes']} test episodes have an "
             f"(action, object, place) combination that none of the {result['train_combinations']} training "
             "combinations is.", "",
             "| variant | test episodes | fully right | action | object | place | BLEU-4 (corpus) | grade a-c |",
             "|---|---|---|---|---|---|---|---|"]
    for variant, row in result["variants"].items():
        for label, key in (("all", "all"), ("unseen combinations", "unseen_combinations")):
            s = row[key]
            right = f"{s['fully_right']}/{s['n']} = {_cell(s['fully_correct'])}" if s["n"] else "-"
            lines.append(f"| {variant} | {label} ({s['n']}) | {right} | {_cell(s['action_accuracy'])} | "
                         f"{_cell(s['object_accuracy'])} | {_cell(s['place_accuracy'])} | "
                         f"{_cell(s['corpus_bleu4'], False)} | {_cell(s['grade_a-c'])} |")
    for variant, row in result["variants"].items():
        wrong = [e for e in row["episodes"] if e["grade"] != "a"]
        if wrong:
            lines += ["", f"Not fully right ({variant}):", "",
                      "| episode | layout | truth | unseen combination | caption | grade |",
                      "|---|---|---|---|---|---|"]
            lines += [f"| {e['episode']} | {e['layout_seed']} | {' '.join(str(x) for x in e['truth'])} | "
                      f"{'yes' if e['unseen_combination'] else 'no'} | {e['caption']} | {e['grade']} |" for e in wrong]
    return "\n".join(lines) + "\n"


def write_heldout(out: Path, result: dict[str, Any]) -> Path:
    """OUT/heldout_layouts.json and OUT/heldout_layouts.md (atomically); returns the markdown path."""
    from robocap_msgs_py.files import atomic_write_json, atomic_write_text

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "heldout_layouts.json", result)
    atomic_write_text(out / "heldout_layouts.md", heldout_markdown(result))
    return out / "heldout_layouts.md"
