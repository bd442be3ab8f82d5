"""Learning curve: the fully-right rate against the number of training episodes, for every variant (issue 15).

    python -m robocap_captioner.learning_curve --pool DIR --test DIR --out DIR
        [--sizes 10,25,50,100,250] [--repeats R]
        [--variants vanilla,...,reference,slots_image,slots,slots:held+odometry+whiten+view]
    python -m robocap_captioner.learning_curve --merge DIR... --out DIR

Each point (variant, size N, repeat r) draws N training episodes from the pool, N/5 of each action (seed r), and
tests on every episode of the fixed test set (another generator seed, so no test episode is in the pool). The
seq2seq variants validate (early stopping) on one of 10 stratified groups of the N and train on the rest, through a
frame encoder fitted on those (as `train`); the slot variants fit on all N, `slots` through a frame encoder fitted
on them (`experiment.fit_slot_frame_encoder`). Every point uses the experiment's config (`ExperimentConfig`, seed
`seed + r`). The curve is the mean over repeats.

Writes OUT/learning_curve.json (every point: fully right, object accuracy, seconds) and OUT/learning_curve.png, and
prints the table. `--merge` pools the points of earlier runs (same pool and test set) into one curve, so the cheap
and the costly variants can run apart. Errors print one line `error: --option: problem` and exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from robocap_captioner.cli_common import CliError, load_dataset_dir
from robocap_captioner.cross_validation import stratified_folds
from robocap_captioner.experiment import (
    ExperimentConfig,
    build_vocabulary,
    decode,
    encode_episodes,
    fit_fold_encoder,
    fit_slot_frame_encoder,
    fit_slot_variant,
    reference_tokens,
    score_captions,
    train_variant,
)
from robocap_captioner.experiment.steps import episode_arrays, truth_of
from robocap_captioner.seq2seq import VARIANTS
from robocap_captioner.slot_classifier import (
    DEFAULT_SLOT_ROWS,
    FRAME_VARIANTS,
    SLOT_VARIANTS,
    SlotConfig,
    parse_variant,
    template_caption,
)
from robocap_data.dataset import Dataset, DatasetEpisode
from robocap_data.language.tokens import normalize_caption
from robocap_msgs_py.cli import OneLineParser, fail
from robocap_msgs_py.files import atomic_save_figure, atomic_write_json

CURVE_FORMAT: Final[str] = "robocap-learning-curve/1"
DEFAULT_SIZES: Final[tuple[int, ...]] = (10, 25, 50, 100, 250)
ALL_VARIANTS: Final[tuple[str, ...]] = (*VARIANTS, *DEFAULT_SLOT_ROWS)
"""What `--variants` defaults to: the paper's four and the report's non-neural rows."""


def draw_training_set(pool: Dataset, size: int, seed: int) -> list[int]:
    """`size` pool episode indices, size / 5 of each action kind, drawn with `seed` (sorted)."""
    by_kind: dict[str, list[int]] = {}
    for i, ep in enumerate(pool.episodes):
        by_kind.setdefault(ep.ground_truth.kind.value, []).append(i)
    if size % len(by_kind) or size < 2 * len(by_kind):
        raise ValueError(f"size {size}: must be a multiple of {len(by_kind)} (equal per action), at least "
                         f"{2 * len(by_kind)}")
    per = size // len(by_kind)
    short = {k: len(v) for k, v in by_kind.items() if len(v) < per}
    if short:
        raise ValueError(f"size {size}: the pool has too few episodes of {short} (needs {per} each)")
    rng = np.random.default_rng(seed)
    return sorted(int(i) for k in sorted(by_kind) for i in rng.choice(by_kind[k], size=per, replace=False))


def _score(captions: Sequence[str], test: Sequence[DatasetEpisode]) -> dict[str, float]:
    metrics, _ = score_captions([normalize_caption(c) for c in captions], [reference_tokens(ep) for ep in test],
                                [truth_of(ep) for ep in test])
    return metrics


def train_and_caption(chosen: Sequence[DatasetEpisode], test_eps: Sequence[DatasetEpisode], variants: Sequence[str],
                      config: ExperimentConfig, seed: int, slot_options: Mapping[str, Any] | None = None
                      ) -> list[tuple[str, list[str], float]]:
    """Train each of `variants` on the `chosen` episodes as a curve point does (module docstring) and caption every
    test episode: (variant, captions, seconds) in the order seq2seq variants, then slot variants (with the
    SlotConfig fields `slot_options`, e.g. {"object_signature": "held", "odometry": True})."""
    out: list[tuple[str, list[str], float]] = []
    seq2seq = [v for v in variants if v in VARIANTS]
    if seq2seq:
        t0 = time.perf_counter()
        groups = stratified_folds([ep.ground_truth.kind.value for ep in chosen], 10, seed)
        val_local = set(groups[0].test)
        train_eps = [ep for j, ep in enumerate(chosen) if j not in val_local]
        val_eps = [ep for j, ep in enumerate(chosen) if j in val_local]
        encoder, _ = fit_fold_encoder(train_eps, config, seed)
        train_enc, val_enc = encode_episodes(encoder, train_eps), encode_episodes(encoder, val_eps)
        test_enc = encode_episodes(encoder, test_eps)
        vocab = build_vocabulary(train_eps)
        shared = time.perf_counter() - t0
        for variant in seq2seq:
            t = time.perf_counter()
            model, _ = train_variant(variant, train_enc, train_eps, val_enc, val_eps, vocab, encoder, config, seed)
            caps = [decode(model, e.inputs(variant), vocab, config.decode.beam_size, config.decode.length_penalty).text
                    for e in test_enc]
            out.append((variant, caps, shared + time.perf_counter() - t))
    slot_config = SlotConfig(**{**dict(slot_options or {}), "seed": seed})
    for variant in (v for v in variants if v in SLOT_VARIANTS):
        t = time.perf_counter()
        if variant in FRAME_VARIANTS:
            frames_encoder = fit_slot_frame_encoder(chosen, config, seed)
            model_s = fit_slot_variant(variant, chosen, slot_config, frames_encoder)
            caps = [model_s.caption_frames(frames_encoder.features(*episode_arrays(ep))) for ep in test_eps]
        else:
            model_s = fit_slot_variant(variant, chosen, slot_config)
            caps = [template_caption(*model_s.predict(*episode_arrays(ep))) for ep in test_eps]
        out.append((variant, caps, time.perf_counter() - t))
    return out


def curve_point(pool: Dataset, test: Dataset, size: int, repeat: int, variants: Sequence[str],
                config: ExperimentConfig) -> list[dict[str, Any]]:
    """The points of `variants` at (size, repeat): one record per variant (see the module docstring)."""
    seed = config.seed + repeat
    ids = draw_training_set(pool, size, seed)
    chosen = [pool.episodes[i] for i in ids]
    test_eps = list(test.episodes)
    out: list[dict[str, Any]] = []
    plain = [v for v in variants if ":" not in v]
    runs = train_and_caption(chosen, test_eps, plain, config, seed) if plain else []
    for spec in (v for v in variants if ":" in v):  # a slot variant with SlotConfig options, named by its spec
        variant, options = parse_variant(spec)
        runs += [(spec, caps, sec) for _, caps, sec in train_and_caption(chosen, test_eps, [variant], config, seed,
                                                                          options)]
    for variant, captions, seconds in runs:
        m = _score(captions, test_eps)
        out.append({"variant": variant, "size": size, "repeat": repeat, "seed": seed, "train_episodes": ids,
                    "fully_correct": m["fully_correct"], "object_accuracy": m["object_accuracy"],
                    "action_accuracy": m["action_accuracy"], "place_accuracy": m["place_accuracy"],
                    "n_test": len(test_eps), "seconds": round(seconds, 1)})
    return out


def curve_table(points: Sequence[dict[str, Any]]) -> tuple[list[int], dict[str, dict[int, float]]]:
    """(sizes, variant -> size -> mean fully-right over repeats)."""
    sizes = sorted({int(p["size"]) for p in points})
    table: dict[str, dict[int, float]] = {}
    for v in _ordered({p["variant"] for p in points}):
        for s in sizes:
            vals = [float(p["fully_correct"]) for p in points if p["variant"] == v and p["size"] == s]
            if vals:
                table.setdefault(v, {})[s] = float(np.mean(vals))
    return sizes, table


def format_table(points: Sequence[dict[str, Any]]) -> str:
    sizes, table = curve_table(points)
    reps = {(p["variant"], p["size"]): 0 for p in points}
    for p in points:
        reps[(p["variant"], p["size"])] += 1
    head = "| variant | " + " | ".join(f"{s} episodes" for s in sizes) + " |"
    lines = [head, "|" + "---|" * (len(sizes) + 1)]
    for v, row in table.items():
        cells = [f"{row[s]:.1f} ({reps[(v, s)]})" if s in row else "-" for s in sizes]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_curve(points: Sequence[dict[str, Any]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes, table = curve_table(points)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for v, row in table.items():
        xs = [s for s in sizes if s in row]
        style = "--" if v.partition(":")[0] in SLOT_VARIANTS else "-"
        ax.plot(xs, [row[s] for s in xs], style, marker="o", label=v)
    ax.set_xscale("log")
    ax.set_xticks(sizes)
    ax.set_xticklabels([str(s) for s in sizes])
    ax.set_xlabel("training episodes (20 captions each)")
    ax.set_ylabel("fully right on the test set (%)")
    ax.set_ylim(0, 102)
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    atomic_save_figure(fig, path)


def write_curve(out: Path, points: Sequence[dict[str, Any]], info: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    rank = {v: i for i, v in enumerate(_ordered({p["variant"] for p in points}))}
    ordered = sorted(points, key=lambda p: (rank[p["variant"]], p["size"], p["repeat"]))
    atomic_write_json(out / "learning_curve.json", {"format": CURVE_FORMAT, **info, "points": ordered})
    plot_curve(ordered, out / "learning_curve.png",
               f"pool {info['pool']} (seed {info['pool_seed']}), test {info['test']} (seed {info['test_seed']}, "
               f"{info['n_test']} episodes)")


def _read(path: Path) -> dict[str, Any]:
    try:
        data = json.loads((path / "learning_curve.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CliError("--merge", f"{path}: no readable learning_curve.json ({exc})") from None
    if data.get("format") != CURVE_FORMAT:
        raise CliError("--merge", f"{path}: format {data.get('format')!r}, expected {CURVE_FORMAT!r}")
    return dict(data)


def _int_list(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def _ordered(names: set[str]) -> list[str]:
    """Variants in ALL_VARIANTS' order, then variants with options (slots:held+...) by name."""
    return [v for v in ALL_VARIANTS if v in names] + sorted(n for n in names if n not in ALL_VARIANTS)


def _names(text: str) -> tuple[str, ...]:
    names = tuple(v.strip() for v in text.split(",") if v.strip())
    bad = []
    for n in names:
        if ":" in n:
            try:
                parse_variant(n)
            except ValueError as exc:
                bad.append(f"{n} ({exc})")
        elif n not in ALL_VARIANTS:
            bad.append(n)
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown variant(s) {bad}; choose from {list(ALL_VARIANTS)}, or a slot "
                                         "variant with options such as slots:held+odometry+whiten+view")
    return names


def main(argv: Sequence[str] | None = None) -> int:
    """0 ok, 2 bad arguments or data."""
    p = OneLineParser(prog="learning_curve", description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--pool", help="dataset the training episodes are drawn from")
    p.add_argument("--test", help="dataset every point is tested on (another generator seed than the pool)")
    p.add_argument("--out", required=True, help="folder for learning_curve.json and learning_curve.png")
    p.add_argument("--sizes", type=_int_list, default=DEFAULT_SIZES, help="training set sizes (multiples of 5)")
    p.add_argument("--repeats", type=int, default=1, help="draws per size (seeds seed .. seed + repeats - 1)")
    p.add_argument("--variants", type=_names, default=ALL_VARIANTS, help="comma-separated variants")
    p.add_argument("--seed", type=int, default=0, help="experiment seed (ExperimentConfig.seed)")
    p.add_argument("--merge", nargs="+", metavar="DIR", help="pool the points of earlier runs instead")
    args = p.parse_args(argv)
    out = Path(args.out)
    try:
        if args.merge:
            runs = [_read(Path(d)) for d in args.merge]
            keys = ("pool_episodes_sha", "test_episodes_sha")
            if any(tuple(run.get(k) for k in keys) != tuple(runs[0].get(k) for k in keys) for run in runs):
                raise CliError("--merge", "the runs used different pool or test episodes")
            merged: dict[tuple[str, int, int], dict[str, Any]] = {}
            for run in runs:
                for pt in run["points"]:
                    merged[(pt["variant"], pt["size"], pt["repeat"])] = pt
            info = {k: v for k, v in runs[0].items() if k not in ("points", "format")}
            info["commands"] = [c for run in runs for c in run.get("commands", [])]
            write_curve(out, list(merged.values()), info)
            print(format_table(list(merged.values())))
            return 0
        if not args.pool or not args.test:
            raise CliError("--pool", "required with --test (or --merge DIR...)")
        if args.repeats < 1:
            raise CliError("--repeats", f"must be >= 1, got {args.repeats}")
        from robocap_data.dataset import episodes_sha256

        pool = load_dataset_dir(args.pool, "--pool")
        test = load_dataset_dir(args.test, "--test")
        if pool.manifest.seed is not None and pool.manifest.seed == test.manifest.seed:
            raise CliError("--test", "has the pool's generator seed: its episodes would be in the pool")
        for s in args.sizes:
            try:
                draw_training_set(pool, s, 0)
            except ValueError as exc:
                raise CliError("--sizes", str(exc)) from None
        config = ExperimentConfig(seed=args.seed)
        import torch

        torch.set_num_threads(1)
        points: list[dict[str, Any]] = []
        started = time.perf_counter()
        for size in args.sizes:
            for r in range(args.repeats):
                new = curve_point(pool, test, size, r, args.variants, config)
                for pt in new:
                    print(f"{pt['variant']:12s} {size:4d} episodes, repeat {r}: fully right {pt['fully_correct']:5.1f}"
                          f" object {pt['object_accuracy']:5.1f} ({pt['seconds']:.0f} s)", flush=True)
                points.extend(new)
                info = {"pool": str(args.pool), "pool_seed": pool.manifest.seed, "test": str(args.test),
                        "test_seed": test.manifest.seed, "n_test": len(test.episodes),
                        "pool_episodes_sha": episodes_sha256(pool.manifest),
                        "test_episodes_sha": episodes_sha256(test.manifest), "seed": args.seed,
                        "seconds": round(time.perf_counter() - started, 1),
                        "commands": [["learning_curve", *(sys.argv[1:] if argv is None else argv)]]}
                write_curve(out, points, info)  # after every point: an interrupted run keeps what it measured
        print(format_table(points))
    except CliError as e:
        fail(f"{e.option}: {e.message}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
