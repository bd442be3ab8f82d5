"""Train a deployable captioner and write it as a model bundle.

    train --dataset DIR --out BUNDLE_DIR [--variant {vanilla,explicit,implicit,hybrid,all,slots[:OPTIONS]}] [--seed S]
    train --generate 50 --dataset-seed 0 --out BUNDLE_DIR ...

(`ros2 run robocap_captioner train ...` once installed.) The episodes are split 45/5 (stratified by action:
group `--val-group` of 10 validates, the rest trains); the frame encoder (CAE, standardizer, K-means, BPE) is
fitted on the 45 training episodes only, the seq2seq variant is trained on them with early stopping on the 5
validation episodes, and the bundle is written atomically (robocap_captioner.model_bundle.save_bundle) with its
provenance (dataset seed and manifest sha256, split, seeds, configs, training history, library versions),
its validation metrics and, with `--fresh N`, the metrics on N freshly generated episodes (another seed,
never seen). `--variant all` writes one bundle per seq2seq variant under BUNDLE_DIR/<variant>. `--variant slots`
writes the slot classifier beyond the paper (robocap_captioner.slot_classifier, seed `--seed`) fitted on the same
45 training episodes through the same frame encoder, and validated on the same 5; `--variant
slots:held+odometry+whiten+view` sets its options (`slot_classifier.parse_variant`).

Errors in the arguments print one line `error: --option: problem; fix` and exit 2.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, Final

import torch

from robocap_captioner.cli_common import (
    DEFAULT_FRESH_SEED,
    CliError,
    add_dataset_options,
    add_experiment_options,
    dataset_from_bags,
    flat_metrics,
    generate_dataset,
    load_dataset_dir,
    manifest_sha256,
    sigterm_as_interrupt,
    summary_line,
)
from robocap_captioner.experiment import (
    CaptionedSet,
    ExperimentConfig,
    caption_and_score,
    fit_deployment_encoder,
    golden_caption,
    train_deployment_model,
    train_validation_split,
)
from robocap_captioner.seq2seq import VARIANTS
from robocap_captioner.slot_classifier import BEST_SLOTS, FRAME_VARIANTS, parse_variant, slot_spec
from robocap_data.stream.boundaries import fit_end_pose
from robocap_data.stream.end_pose import EndPoseModel
from robocap_msgs_py.cli import OneLineParser as Parser
from robocap_msgs_py.cli import fail, int_option
from robocap_msgs_py.config import OptionTable, to_dict
from robocap_msgs_py.files import writable_directory_problem
from robocap_msgs_py.provenance import cpu_model, git_commit

DEFAULT_VARIANT: Final[str] = "implicit"
"""The variant of the shipped default bundle: of the paper's four, the best in the 10-fold evaluation; at the
shipped budget it also beats the slots variant live (src/robocap_captioner/models/README.md)."""


# ----------------------------------------------------------------------------------------------------------


def build_parser() -> tuple[argparse.ArgumentParser, OptionTable]:
    """The parser, and the table of its ExperimentConfig options (`verify_bundle` replays a recipe with it)."""
    p = Parser(prog="train", description=(__doc__ or "").split("\n\n")[0],
               formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_dataset_options(p, bags=True)
    p.add_argument("--out", required=True, metavar="BUNDLE_DIR", help="bundle directory to write (replaced)")
    p.add_argument("--variant", type=_variant_option, default=DEFAULT_VARIANT,
                   help=f"captioner variant: {', '.join(VARIANTS)}, 'all' (BUNDLE_DIR/<variant> for each of them) or "
                        "'slots' (the slot classifier beyond the paper), with options after a colon joined by + "
                        f"(held, odometry, whiten, view; e.g. {BEST_SLOTS})")
    p.add_argument("--val-group", type=int_option(0), default=0,
                   help="which of the 10 stratified groups validates (the rest trains)")
    p.add_argument("--split-seed", type=int_option(0), default=0, help="seed of the stratified split")
    p.add_argument("--fresh", metavar="N", type=int_option(0), default=0,
                   help="also score the bundle on N freshly simulated episodes (a multiple of 5)")
    p.add_argument("--fresh-seed", type=int_option(0), default=DEFAULT_FRESH_SEED,
                   help="generator seed of the fresh episodes")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p, add_experiment_options(p, folds=False)


def _variant_option(text: str) -> str:
    """argparse type of --variant: a seq2seq variant, 'all', or a frame-reading slot variant spec."""
    if text in (*VARIANTS, "all"):
        return text
    try:
        variant, _ = parse_variant(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if variant not in FRAME_VARIANTS:
        raise argparse.ArgumentTypeError(f"{text!r}: a bundle captions closed actions, which carry frames, not camera "
                                         f"images; choose {', '.join(VARIANTS)}, all or {'/'.join(FRAME_VARIANTS)}")
    return text


def _is_slot_variant(spec: str) -> bool:
    return spec not in (*VARIANTS, "all")


def experiment_config(table: OptionTable, args: argparse.Namespace) -> ExperimentConfig:
    """The ExperimentConfig of the options (a bad value exits 2 with one line naming its option)."""
    # A slot-classifier bundle trains no seq2seq variant; the config's variants are then unused.
    variants = tuple(VARIANTS) if args.variant == "all" or _is_slot_variant(args.variant) else (args.variant,)
    return table.build(ExperimentConfig, args, ExperimentConfig(variants=variants))


def _check_args(args: argparse.Namespace, config: ExperimentConfig) -> None:
    if args.dataset is None and args.generate is None and args.bag is None:
        raise CliError("--dataset",
                       "required (or --generate N, or --bag BAG... --captions CSV); e.g. --dataset data/dataset")
    if args.captions and args.bag is None:
        raise CliError("--captions", "only used with --bag")
    if args.generate is not None and args.generate % 5:
        raise CliError("--generate", f"must be a multiple of 5 (equal episodes per action), got {args.generate}")
    if args.fresh and args.fresh % 5:
        raise CliError("--fresh", f"must be a multiple of 5 (equal episodes per action), got {args.fresh}")
    if args.val_group >= 10:
        raise CliError("--val-group", f"must be in 0..9, got {args.val_group}")
    if config.encoder.kmeans.k is None:
        raise CliError("--k", "a deployment model needs a fixed k; pass the evaluation's elbow choice or 150")
    from robocap_data.bundle import BundleError, check_writable

    outs = [Path(args.out)] if args.variant != "all" else [Path(args.out) / v for v in config.variants]
    try:
        if args.variant == "all":
            problem = writable_directory_problem(args.out)
            if problem is not None:
                raise CliError("--out", f"{args.out} {problem}; choose another path")
        for out in outs:
            check_writable(out)
    except BundleError as exc:
        raise CliError("--out", str(exc)) from None


def train_bundles(args: argparse.Namespace, config: ExperimentConfig, dataset: Any, fresh: Any | None,
                  saving: list[tuple[Path, bytes | None]] | None = None) -> list[tuple[Path, str]]:
    """Fit, train, score and save one bundle per variant of `config`; returns (bundle path, summary) per variant.
    Before each save, the path and the manifest bytes there (None if none) are appended to `saving`, so an
    interrupted run can tell what it wrote."""
    from robocap_captioner.model_bundle import bundle_layout, save_bundle

    progress = not args.quiet
    if len(dataset.episodes) < 10:
        raise CliError("--dataset", f"{len(dataset.episodes)} episodes are too few for a 10-group split; "
                                    "use at least 10 (the paper has 50)")
    train_ids, val_ids = train_validation_split(dataset, 10, args.split_seed, args.val_group)
    fitted = fit_deployment_encoder(dataset, train_ids, config, progress=progress)
    val_eps = [dataset.episodes[i] for i in val_ids]
    try:
        end_pose: EndPoseModel | None = fit_end_pose(dataset.episodes[i].recording for i in train_ids)
    except ValueError as exc:  # e.g. no action pauses inside: nothing tells its end from a pause; stillness only
        end_pose = None
        if progress:
            print(f"no end-pose model ({exc}): the segmenter will close actions by stillness only")
    if _is_slot_variant(args.variant):
        return [_train_slot_bundle(args, config, dataset, fresh, saving, train_ids, val_ids, fitted, end_pose)]
    out: list[tuple[Path, str]] = []
    decoding = config.decode
    for variant in config.variants:
        trained = train_deployment_model(dataset, train_ids, val_ids, fitted.encoder, variant, config, progress)
        val: CaptionedSet = caption_and_score(trained.model, trained.vocab, fitted.encoder, val_eps,
                                              decoding.beam_size, decoding.length_penalty)
        metrics: dict[str, Any] = flat_metrics("val_", val.metrics)
        lines = [summary_line(f"{variant} validation", val.metrics)]
        fresh_set: CaptionedSet | None = None
        if fresh is not None:
            fresh_set = caption_and_score(trained.model, trained.vocab, fitted.encoder, list(fresh.episodes),
                                          decoding.beam_size, decoding.length_penalty)
            metrics.update(flat_metrics("fresh_", fresh_set.metrics))
            lines.append(summary_line(f"{variant} fresh seed {fresh.manifest.seed}", fresh_set.metrics))
        provenance = _provenance(args, config, dataset, train_ids, val_ids, fitted)
        provenance.update({
            "experiment_config": to_dict(replace(config, variants=(variant,))),
            "train_config": to_dict(config.train_config(config.seed)),
            "train_history": trained.history.to_dict(),
            "seconds": {"segmenter": fitted.seconds, "seq2seq": trained.seconds},
            "validation": val.to_dict(),
            "golden": golden_caption(trained.model, trained.vocab, fitted.encoder, decoding.beam_size),
        })
        if fresh is not None and fresh_set is not None:
            provenance["fresh"] = _fresh_provenance(fresh, fresh_set)
        path = Path(args.out) / variant if args.variant == "all" else Path(args.out)
        if saving is not None:
            manifest = path / "manifest.json"
            saving.append((path, manifest.read_bytes() if manifest.is_file() else None))
        save_bundle(path, trained.model, trained.vocab, fitted.encoder, provenance, metrics,
                    layout=bundle_layout(dataset.manifest.layout, fitted.encoder), end_pose_model=end_pose)
        out.append((path, "\n".join(lines)))
    return out


def _provenance(args: argparse.Namespace, config: ExperimentConfig, dataset: Any, train_ids: Sequence[int],
                val_ids: Sequence[int], fitted: Any) -> dict[str, Any]:
    """The provenance fields every bundle of `train` has (data, split, segmenter, machine, command)."""
    from robocap_data.dataset import episodes_sha256

    return {
        "dataset_seed": int(dataset.manifest.seed) if dataset.manifest.seed is not None else -1,
        "fold": -1,
        "train_seed": config.seed,
        "dataset_manifest_sha256": manifest_sha256(dataset),
        "dataset_episodes_sha256": episodes_sha256(dataset.manifest),
        "dataset_episodes": len(dataset.episodes),
        "dataset_mode": str(dataset.manifest.generator.get("mode", "isolated")),
        "split": {"scheme": f"stratified 10 groups, seed {args.split_seed}, group {args.val_group} validates",
                  "split_seed": args.split_seed, "val_group": args.val_group, "train": list(train_ids),
                  "validation": list(val_ids)},
        "segmenter_fit": fitted.report.to_dict(),
        "git_commit": git_commit(Path(__file__).resolve().parent),
        "command": ["train", *getattr(args, "argv", [])],
        "torch_threads": torch.get_num_threads(),
        "cpu": cpu_model(),
    }


def _fresh_provenance(fresh: Any, scored: CaptionedSet) -> dict[str, Any]:
    """The provenance of a bundle's fresh-episode check (which data, and how the bundle did on it)."""
    return {"dataset_seed": fresh.manifest.seed, "num_episodes": len(fresh.episodes),
            "dataset_manifest_sha256": manifest_sha256(fresh), **scored.to_dict()}


def _train_slot_bundle(args: argparse.Namespace, config: ExperimentConfig, dataset: Any, fresh: Any | None,
                       saving: list[tuple[Path, bytes | None]] | None, train_ids: Sequence[int],
                       val_ids: Sequence[int], fitted: Any, end_pose: EndPoseModel | None) -> tuple[Path, str]:
    """Fit the slot classifier `args.variant` (a spec, `slot_classifier.parse_variant`) on the training episodes
    through the fitted frame encoder, score it on the validation (and fresh) episodes, and save it as a
    slot-classifier bundle (with the end-pose model, as the seq2seq bundles)."""
    from robocap_captioner.experiment import fit_slot_variant
    from robocap_captioner.model_bundle import bundle_layout, save_slot_bundle, template_vocabulary

    start = time.perf_counter()
    variant, spec_config = slot_spec(args.variant)
    slot_config = replace(spec_config, seed=config.seed)
    model = fit_slot_variant(variant, [dataset.episodes[i] for i in train_ids], slot_config, fitted.encoder)
    fit_seconds = time.perf_counter() - start
    vocab = template_vocabulary(model)
    val = caption_and_score(model, vocab, fitted.encoder, [dataset.episodes[i] for i in val_ids])
    metrics: dict[str, Any] = flat_metrics("val_", val.metrics)
    lines = [summary_line(f"{args.variant} validation", val.metrics)]
    provenance = _provenance(args, config, dataset, train_ids, val_ids, fitted)
    provenance.update({
        "slot_variant": args.variant,
        "slot_config": to_dict(slot_config),
        "experiment_config": to_dict(config),
        "seconds": {"segmenter": fitted.seconds, "slot_model": fit_seconds},
        "validation": val.to_dict(),
    })
    if fresh is not None:
        fresh_set = caption_and_score(model, vocab, fitted.encoder, list(fresh.episodes))
        metrics.update(flat_metrics("fresh_", fresh_set.metrics))
        lines.append(summary_line(f"{args.variant} fresh seed {fresh.manifest.seed}", fresh_set.metrics))
        provenance["fresh"] = _fresh_provenance(fresh, fresh_set)
    path = Path(args.out)
    if saving is not None:
        manifest = path / "manifest.json"
        saving.append((path, manifest.read_bytes() if manifest.is_file() else None))
    save_slot_bundle(path, model, fitted.encoder, provenance, metrics,
                     layout=bundle_layout(dataset.manifest.layout, fitted.encoder), end_pose_model=end_pose)
    return path, "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point: 0 ok, 2 bad arguments or input, 130 interrupted."""
    arg_list = list(sys.argv[1:] if argv is None else argv)
    parser, table = build_parser()
    args = parser.parse_args(arg_list)
    args.argv = arg_list
    config = experiment_config(table, args)
    torch.set_num_threads(1)
    start = time.perf_counter()
    saving: list[tuple[Path, bytes | None]] = []
    try:
        with sigterm_as_interrupt(), tempfile.TemporaryDirectory(prefix="robocap-train-") as tmp:
            _check_args(args, config)
            if args.dataset is not None:
                dataset = load_dataset_dir(args.dataset)
            elif args.bag is not None:
                dataset = dataset_from_bags(args, Path(tmp) / "from_bags")
            else:
                dataset = generate_dataset(Path(tmp) / "dataset", args.generate, args.dataset_seed, not args.quiet,
                                           mode=args.generate_mode)
            fresh = None
            if args.fresh:
                fresh = generate_dataset(Path(tmp) / "fresh", args.fresh, args.fresh_seed, not args.quiet, "--fresh")
            results = train_bundles(args, config, dataset, fresh, saving)
            for path, text in results:
                size = sum(f.stat().st_size for f in path.iterdir() if f.is_file())
                print(text)
                print(f"wrote {path} ({size / 1e6:.2f} MB)")
            print(f"total {time.perf_counter() - start:.1f} s")
    except CliError as e:
        fail(f"{e.option}: {e.message}")
    except KeyboardInterrupt:
        written = [str(path) for path, before in saving if _manifest_changed(path, before)]
        fail(f"interrupted; wrote only {', '.join(written)}" if written else "interrupted; no bundle was written",
             130)
    return 0


def _manifest_changed(path: Path, before: bytes | None) -> bool:
    """Whether a (complete: the manifest goes in last) new bundle is at `path` instead of what was there."""
    manifest = path / "manifest.json"
    try:
        return manifest.read_bytes() != before
    except OSError:
        return False


if __name__ == "__main__":
    sys.exit(main())
