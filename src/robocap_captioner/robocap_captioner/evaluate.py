"""The paper's evaluation: 10-fold cross-validation of the four variants, plus a fresh-seed test set.

    evaluate [--dataset DIR | --generate 50 --dataset-seed 0] [--out out/eval] [--workers 2]
             [--variant all] [--bundle PATH] [--fresh 25 --fresh-seed 1000 | --no-fresh]
    evaluate --heldout-train DIR --heldout-test DIR [--heldout-variants reference,slots] [--out DIR]

(`ros2 run robocap_captioner evaluate ...` once installed.) Every fold (40/5/5 episodes, stratified by
action, each episode tested once) fits its own frame encoder on its training episodes and trains all
selected variants on the same split (`robocap_captioner.experiment.run_fold`); folds run in parallel in
`--workers` spawned processes with one torch thread each. The elbow curve is computed once, on fold 0's
training frames (for the report; with `--k elbow` its choice is used for every fold). Then the default
bundle (or `--bundle`) captions `--fresh` newly simulated episodes of another seed, which no model has seen.
On the same folds, the non-neural rows of `--slot-variants` (`robocap_captioner.slot_classifier`): the
`reference` slot classifier every variant is read against, and `slots`, the variant beyond the paper, with and
without its options; the frame-reading ones read each fold's frames through that fold's frame encoder (skip them
with `--no-slot-rows`).
The report folder gets report.md, results.json, folds/fold_NN.json and the PNG plots (`report.py`).
`--heldout-train/--heldout-test` instead trains on one dataset and scores another whose home layouts it never saw,
all episodes and unseen (action, object, place) combinations apart (`robocap_captioner.heldout_layouts`).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from robocap_captioner.cli_common import (
    DEFAULT_FRESH_SEED,
    CliError,
    add_dataset_options,
    add_experiment_options,
    generate_dataset,
    load_dataset_dir,
    manifest_sha256,
    sigterm_as_interrupt,
    summary_line,
)
from robocap_captioner.cross_validation import Fold
from robocap_captioner.experiment import (
    CaptionedSet,
    ElbowResult,
    ExperimentConfig,
    FoldResult,
    caption_and_score,
    elbow_k,
    make_folds,
    pool_results,
    read_experiment_config,
    run_fold,
    with_k,
)
from robocap_captioner.seq2seq import VARIANTS
from robocap_captioner.slot_classifier import DEFAULT_SLOT_ROWS, parse_variant, slot_spec
from robocap_msgs_py.cli import OneLineParser as Parser
from robocap_msgs_py.cli import fail, int_option
from robocap_msgs_py.config import OptionTable, to_dict
from robocap_msgs_py.files import writable_directory_problem

# ----------------------------------------------------------------------------------------------------------
# Worker processes (spawn): each loads the dataset once and runs folds with one torch thread.

_WORKER_DATASET: Any = None


def _init_worker(dataset_path: str, threads: int) -> None:
    global _WORKER_DATASET
    torch.set_num_threads(threads)
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    from robocap_data.dataset import load_dataset

    _WORKER_DATASET = load_dataset(dataset_path)


def _fold_task(fold: dict[str, Any], config: dict[str, Any], k: int | None, with_elbow: bool,
               slot_variants: list[str]) -> dict[str, Any]:
    f = Fold(int(fold["index"]), tuple(fold["train"]), tuple(fold["validation"]), tuple(fold["test"]))
    result = run_fold(_WORKER_DATASET, f, read_experiment_config(config), k=k, with_elbow=with_elbow,
                      slot_variants=slot_variants)
    return result.to_dict()


def _elbow_task(fold: dict[str, Any], config: dict[str, Any]) -> dict[str, Any]:
    f = Fold(int(fold["index"]), tuple(fold["train"]), tuple(fold["validation"]), tuple(fold["test"]))
    return elbow_k(_WORKER_DATASET, f, read_experiment_config(config)).to_dict()


def _fold_dict(f: Fold) -> dict[str, Any]:
    return {"index": f.index, "train": list(f.train), "validation": list(f.validation), "test": list(f.test)}


def run_cross_validation(dataset: Any, config: ExperimentConfig, workers: int, folds: Sequence[Fold] | None = None,
                         progress: bool = True, slot_variants: Sequence[str] = ()
                         ) -> tuple[list[FoldResult], ElbowResult | None, int]:
    """Run the folds (all of `make_folds` by default) on `workers` processes (0 or 1: in this process), with the
    non-neural rows `slot_variants` on each fold (`run_fold`).

    Returns the fold results (by fold index), the elbow result (fold 0's training frames; None when fold 0
    is not run) and the k used.
    """
    folds = list(folds) if folds is not None else make_folds(dataset, config)
    cfg = to_dict(config)
    configured_k = config.encoder.kmeans.k
    has_fold0 = any(f.index == 0 for f in folds)
    fold0 = next((f for f in folds if f.index == 0), folds[0])
    elbow: ElbowResult | None = None
    results: list[FoldResult] = []
    bar = tqdm(total=len(folds) + (configured_k is None), desc="cross-validation", unit="fold",
               disable=not progress)
    if workers <= 1:
        k = configured_k
        if k is None:
            elbow = elbow_k(dataset, fold0, config)
            k = elbow.chosen_k
            bar.update(1)
        for f in folds:
            r = run_fold(dataset, f, config, k=k, with_elbow=(configured_k is not None and f.index == 0),
                         slot_variants=slot_variants)
            results.append(r)
            bar.update(1)
    else:
        ctx = get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(str(dataset.path), 1)) as pool:
            k = configured_k
            if k is None:
                elbow = ElbowResult.from_dict(pool.submit(_elbow_task, _fold_dict(fold0), cfg).result())
                k = elbow.chosen_k
                bar.update(1)
            # Fold 0 first: it also computes the elbow curve, so it is the longest.
            ordered = sorted(folds, key=lambda f: (f.index != 0, f.index))
            futures: list[Future[dict[str, Any]]] = [
                pool.submit(_fold_task, _fold_dict(f), cfg, k, configured_k is not None and f.index == 0,
                            list(slot_variants))
                for f in ordered]
            try:
                for fut in as_completed(futures):
                    r = FoldResult.from_dict(fut.result())
                    results.append(r)
                    bar.set_postfix(last=f"fold {r.fold} {r.total_seconds:.0f}s")
                    bar.update(1)
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
    bar.close()
    results.sort(key=lambda r: r.fold)
    if elbow is None and has_fold0:
        elbow = next((r.elbow for r in results if r.fold == 0), None)
    assert k is not None
    return results, elbow, k


def score_bundle_on(bundle_path: Path, dataset: Any, beam_size: int) -> tuple[CaptionedSet, dict[str, Any]]:
    """Caption every episode of `dataset` with the bundle (offline, whole actions) and score them."""
    from robocap_captioner.model_bundle import load_bundle

    b = load_bundle(bundle_path)
    scored = caption_and_score(b.model, b.vocab, b.frame_encoder, list(dataset.episodes), beam_size)
    info = {"bundle": str(bundle_path), "variant": b.variant, "bundle_provenance_dataset_seed":
            b.provenance.get("dataset_seed"), "bundle_train_seed": b.provenance.get("train_seed")}
    return scored, info


FRESH_MODES = ("isolated", "stream", "both")


def score_fresh_sets(bundle_path: Path, out: Path, mode: str, episodes: int, seed: int, beam_size: int,
                     progress: bool, fresh_dataset: str | None = None) -> dict[str, dict[str, Any]]:
    """The bundle's scores on fresh episodes of generator seed `seed`, per generator mode ('isolated', 'stream'):
    simulated into out/fresh_dataset and out/fresh_stream_dataset (or `fresh_dataset` for the isolated set)."""
    out_sets: dict[str, dict[str, Any]] = {}
    for m in (("isolated", "stream") if mode == "both" else (mode,)):
        if m == "isolated" and fresh_dataset is not None:
            ds = load_dataset_dir(fresh_dataset, "--fresh-dataset")
        else:
            folder = out / ("fresh_dataset" if m == "isolated" else "fresh_stream_dataset")
            ds = generate_dataset(folder, episodes, seed, progress, "--fresh", mode=m)
        try:
            scored, info = score_bundle_on(bundle_path, ds, beam_size)
        except Exception as e:  # a broken bundle: BundleError names the file and field
            raise CliError("--bundle", f"{e}") from None
        out_sets[m] = {**info, "mode": m, "dataset_seed": ds.manifest.seed, "num_episodes": len(ds.episodes),
                       "dataset_manifest_sha256": manifest_sha256(ds), "dataset": ds, **scored.to_dict()}
    return out_sets


def fresh_markdown(sets: dict[str, dict[str, Any]]) -> str:
    """Isolated and in-stream fresh sets side by side."""
    keys = [("fully correct", "fully_correct"), ("action", "action_accuracy"), ("object", "object_accuracy"),
            ("place", "place_accuracy"), ("BLEU-4 (corpus)", "corpus_bleu4"), ("grade a-c", "grade_a-c")]
    first = next(iter(sets.values()))
    lines = [f"# Fresh episodes: bundle `{first['bundle']}` ({first['variant']})", "",
             f"Generator seed {first['dataset_seed']}; isolated: each episode one action from a fresh start; stream: "
             "the segments the live segmenter closes in continuous runs (each action starts where the last one "
             "left the robot).", "",
             "| figure | " + " | ".join(f"{m} ({s['num_episodes']} episodes)" for m, s in sets.items()) + " |",
             "|---|" + "---|" * len(sets)]
    lines += [f"| {name} | " + " | ".join(f"{s['metrics'][key]:.1f} %" if key != "corpus_bleu4"
                                          else f"{s['metrics'][key]:.1f}" for s in sets.values()) + " |"
              for name, key in keys]
    for m, s in sets.items():
        wrong = [(e, t, c, g) for e, c, t, g in zip(s["episodes"], s["captions"], s["truths"], s["grades"],
                                                    strict=True) if g != "a"]
        if wrong:
            lines += ["", f"Not fully right ({m}):", "", "| episode | truth | caption | grade |", "|---|---|---|---|"]
            lines += [f"| {e} | {' '.join(str(x) for x in t)} | {c} | {g} |" for e, t, c, g in wrong]
    return "\n".join(lines) + "\n"


def _variant_specs(text: str, option: str, slot_only: bool = False) -> tuple[str, ...]:
    """The comma-separated variant specs of `option` (`slot_classifier.parse_variant`); CliError naming it."""
    names = tuple(v.strip() for v in text.split(",") if v.strip())
    if not names:
        raise CliError(option, f"no variant in {text!r}; e.g. reference,slots")
    if len(set(names)) != len(names):
        raise CliError(option, f"a variant is named twice in {text!r}")
    for n in names:
        try:
            (slot_spec if slot_only else parse_variant)(n)
        except ValueError as e:
            raise CliError(option, f"{e}" + ("; seq2seq variants go in --variant" if slot_only else "")) from None
    return names


def _heldout_only(args: argparse.Namespace, config: ExperimentConfig) -> int:
    """--heldout-train/--heldout-test: train on one, score the other (held-out layouts), write the section."""
    from robocap_captioner.heldout_layouts import heldout_evaluation, split_problem, write_heldout

    if args.heldout_train is None or args.heldout_test is None:
        missing = "--heldout-test" if args.heldout_test is None else "--heldout-train"
        raise CliError(missing, "required with " + ("--heldout-train" if missing == "--heldout-test"
                                                     else "--heldout-test") + "; pass a dataset DIR")
    variants = _variant_specs(args.heldout_variants, "--heldout-variants")
    out = Path(args.out)
    problem = writable_directory_problem(out)
    if problem is not None:
        raise CliError("--out", f"{out} {problem}; choose another path")
    train = load_dataset_dir(args.heldout_train, "--heldout-train")
    test = load_dataset_dir(args.heldout_test, "--heldout-test")
    problem = split_problem(train, test)
    if problem is not None:
        raise CliError("--heldout-test", problem)
    result = heldout_evaluation(train, test, variants, config)
    path = write_heldout(out, result)
    for variant, row in result["variants"].items():
        for key in ("all", "unseen_combinations"):
            m = row[key]
            if m["n"]:
                print(f"{variant:10s} {key:20s} n={m['n']:3d} fully right {m['fully_correct']:5.1f} % action "
                      f"{m['action_accuracy']:5.1f} object {m['object_accuracy']:5.1f} "
                      f"place {m['place_accuracy']:5.1f}")
    print(f"report: {path} ({result['seconds']:.0f} s)")
    return 0


def _fresh_only(args: argparse.Namespace, bundle_path: Path, beam_size: int) -> int:
    out = Path(args.out)
    sets = score_fresh_sets(bundle_path, out, args.fresh_mode, args.fresh, args.fresh_seed, beam_size,
                            not args.quiet, args.fresh_dataset)
    for m, s in sets.items():
        print(summary_line(f"fresh seed {s['dataset_seed']}, {m} ({s['variant']} bundle)", s["metrics"]))
    from robocap_msgs_py.files import atomic_write_json, atomic_write_text

    atomic_write_json(out / "fresh.json", {m: {k: v for k, v in s.items() if k != "dataset"} for m, s in sets.items()})
    atomic_write_text(out / "fresh.md", fresh_markdown(sets))
    print(f"report: {out / 'fresh.md'}")
    return 0


# ----------------------------------------------------------------------------------------------------------
# CLI


def build_parser() -> tuple[argparse.ArgumentParser, OptionTable]:
    """The parser, and the table of its ExperimentConfig options."""
    p = Parser(prog="evaluate", description=(__doc__ or "").split("\n\n")[0],
               formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_dataset_options(p)
    p.add_argument("--out", default="out/eval", metavar="DIR", help="report folder (created or updated)")
    p.add_argument("--variant", choices=[*VARIANTS, "all"], default="all", help="variants to cross-validate")
    p.add_argument("--only-folds", metavar="I,J", default=None,
                   help="run only these fold indices (quick checks; the report then covers only them)")
    p.add_argument("--workers", type=int_option(0), default=2, help="fold processes (0 or 1: no subprocesses)")
    p.add_argument("--bundle", metavar="DIR", default=None,
                   help="bundle for the fresh-seed test set (default: the shipped default bundle)")
    p.add_argument("--fresh", metavar="N", type=int_option(5), default=25,
                   help="fresh-seed test episodes to simulate (a multiple of 5)")
    p.add_argument("--fresh-seed", type=int_option(0), default=DEFAULT_FRESH_SEED, help="seed of the fresh set")
    p.add_argument("--fresh-dataset", metavar="DIR", default=None, help="use this dataset as the fresh set")
    p.add_argument("--no-fresh", action="store_true", help="skip the fresh-seed test set")
    p.add_argument("--slot-variants", metavar="V,W", default=None,
                   help="non-neural rows fitted and scored on the same folds (the reference slot classifier and the "
                        "slots variants beyond the paper, with options as in --heldout-variants; default "
                        f"{','.join(DEFAULT_SLOT_ROWS)})")
    p.add_argument("--no-slot-rows", action="store_true", help="skip the non-neural rows (--slot-variants)")
    p.add_argument("--fresh-mode", choices=FRESH_MODES, default="isolated",
                   help="fresh episodes as recorded on their own (isolated, the paper's), as the live segmenter closes "
                        "them in continuous runs (stream: each action starts where the last left the robot), or both "
                        "side by side")
    p.add_argument("--fresh-only", action="store_true",
                   help="only caption the fresh set(s) with the bundle (no cross-validation, no --dataset); writes "
                        "fresh.json and fresh.md into --out")
    p.add_argument("--heldout-train", metavar="DIR", default=None,
                   help="held-out layouts: train on this dataset (e.g. generate_dataset --layout-seeds 1-40) ...")
    p.add_argument("--heldout-test", metavar="DIR", default=None,
                   help="... and score this one, whose layouts it never saw (no cross-validation, no fresh set); "
                        "writes heldout_layouts.json and heldout_layouts.md into --out")
    p.add_argument("--heldout-variants", metavar="V,W", default="reference,slots",
                   help="variants trained and scored on the held-out layouts (seq2seq ones too, e.g. implicit; "
                        "slots:held is slots with the held object signature; options after it, joined by +: odometry, "
                        "whiten, view, e.g. slots:held+odometry+whiten+view)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p, add_experiment_options(p, folds=True)


def _only_folds(text: str | None, n_folds: int) -> list[int] | None:
    if text is None:
        return None
    try:
        ids = sorted({int(t) for t in text.split(",") if t.strip()})
    except ValueError:
        raise CliError("--only-folds", f"expected comma-separated fold indices, got {text!r}") from None
    if not ids or ids[0] < 0 or ids[-1] >= n_folds:
        raise CliError("--only-folds", f"indices must be in 0..{n_folds - 1}, got {text!r}")
    return ids


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point: 0 ok, 2 bad arguments or input, 130 interrupted."""
    from robocap_captioner.report import write_report
    from robocap_data.bundle import default_bundle_path

    parser, table = build_parser()
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    start = time.perf_counter()
    variants = tuple(VARIANTS) if args.variant == "all" else (args.variant,)
    config = table.build(ExperimentConfig, args, ExperimentConfig(variants=variants))
    n_folds = config.folds.n_folds
    out = Path(args.out)
    progress = not args.quiet
    timing: dict[str, float] = {}
    try:
        with sigterm_as_interrupt():
            if args.heldout_train is not None or args.heldout_test is not None:
                return _heldout_only(args, config)
            problem = writable_directory_problem(out)
            if problem is not None:
                raise CliError("--out", f"{out} {problem}; choose another path")
            if args.fresh % 5:
                raise CliError("--fresh", f"must be a multiple of 5 (equal episodes per action), got {args.fresh}")
            bundle_path = Path(args.bundle) if args.bundle is not None else default_bundle_path()
            if not args.no_fresh and not (bundle_path / "manifest.json").is_file():
                raise CliError("--bundle", f"{bundle_path} is not a model bundle; train one with `train --dataset "
                                           "DIR --out DIR`, pass --bundle DIR, or --no-fresh")
            if args.fresh_only:
                if args.no_fresh:
                    raise CliError("--fresh-only", "contradicts --no-fresh")
                return _fresh_only(args, bundle_path, config.decode.beam_size)
            if args.fresh_mode != "isolated" and args.fresh_dataset is not None and args.fresh_mode != "both":
                raise CliError("--fresh-dataset", "is an isolated set; with --fresh-mode stream leave it out")
            only = _only_folds(args.only_folds, n_folds)
            if args.no_slot_rows and args.slot_variants is not None:
                raise CliError("--no-slot-rows", "contradicts --slot-variants; give one of them")
            slot_specs = () if args.no_slot_rows else _variant_specs(
                args.slot_variants if args.slot_variants is not None else ",".join(DEFAULT_SLOT_ROWS),
                "--slot-variants", True)
            t = time.perf_counter()
            if args.dataset is not None:
                dataset = load_dataset_dir(args.dataset)
            elif args.generate is not None:
                dataset = generate_dataset(out / "dataset", args.generate, args.dataset_seed, progress,
                                           mode=args.generate_mode)
            else:
                raise CliError("--dataset", "required (or --generate N); e.g. --dataset data/dataset")
            if len(dataset.episodes) < n_folds:
                raise CliError("--folds", f"{n_folds} folds need at least as many episodes; the dataset has "
                                          f"{len(dataset.episodes)}")
            timing["dataset_s"] = time.perf_counter() - t
            folds = make_folds(dataset, config)
            if only is not None:
                folds = [f for f in folds if f.index in only]
            t = time.perf_counter()
            results, elbow, k = run_cross_validation(dataset, config, args.workers, folds, progress, slot_specs)
            timing["cross_validation_s"] = time.perf_counter() - t
            pooled = {v: pool_results(dataset, results, v) for v in config.variants}
            slot_rows = {v: pool_results(dataset, results, v) for v in slot_specs}
            fresh: dict[str, Any] | None = None
            fresh_ds: Any = None
            if not args.no_fresh:
                t = time.perf_counter()
                sets = score_fresh_sets(bundle_path, out, args.fresh_mode, args.fresh, args.fresh_seed,
                                        config.decode.beam_size, progress, args.fresh_dataset)
                timing["fresh_s"] = time.perf_counter() - t
                # The report's fresh set is the isolated one when there is one; the in-stream one goes beside it.
                main_set = sets.get("isolated", sets.get("stream"))
                assert main_set is not None
                fresh_ds = main_set.pop("dataset")
                fresh = dict(main_set)
                if "stream" in sets and "isolated" in sets:
                    fresh["stream"] = {k: v for k, v in sets["stream"].items() if k != "dataset"}
            timing["total_s"] = time.perf_counter() - start
            report_path = write_report(out, dataset=dataset, config=with_k(config, k), folds=results, pooled=pooled,
                                       elbow=elbow, fresh=fresh, fresh_dataset=fresh_ds,
                                       timing=timing, slot_rows=slot_rows)
    except CliError as e:
        fail(f"{e.option}: {e.message}")
    except KeyboardInterrupt:
        fail("interrupted", 130)
    width = max([9, *(len(v) for v in (*slot_rows, *pooled))])
    print(f"{'variant':{width}s} {'BLEU-2/3/4 (paper protocol)':>28s} {'BLEU-2/3/4 (corpus)':>22s} "
          f"{'action':>7s} {'object':>7s} {'place':>6s} {'full':>5s} {'a-c':>5s}")
    for v, p in {**slot_rows, **pooled}.items():
        m = p.metrics
        print(f"{v:{width}s} {m['paper_bleu2']:10.1f}{m['paper_bleu3']:9.1f}{m['paper_bleu4']:9.1f} "
              f"{m['corpus_bleu2']:8.1f}{m['corpus_bleu3']:7.1f}{m['corpus_bleu4']:7.1f} "
              f"{m['action_accuracy']:7.1f} {m['object_accuracy']:7.1f} {m['place_accuracy']:6.1f} "
              f"{m['fully_correct']:5.1f} {m['grade_a-c']:5.1f}")
    if fresh is not None:
        print(summary_line(f"fresh seed {fresh['dataset_seed']}, {fresh['mode']} ({fresh['variant']} bundle)",
                           fresh["metrics"]))
        if "stream" in fresh:
            print(summary_line(f"fresh seed {fresh['dataset_seed']}, stream ({fresh['variant']} bundle)",
                               fresh["stream"]["metrics"]))
    print(f"report: {report_path}")
    print(f"total wall time {timing['total_s']:.1f} s ({timing['total_s'] / 60:.1f} min) with {args.workers} "
          f"worker(s), k = {k}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
