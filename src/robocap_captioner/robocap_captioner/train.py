"""Train a deployable captioner and write it as a model bundle.

    train --dataset DIR --out BUNDLE_DIR [--variant {vanilla,explicit,implicit,hybrid,all}] [--seed S]
    train --generate 50 --dataset-seed 0 --out BUNDLE_DIR ...

(`ros2 run robocap_captioner train ...` once installed.) The episodes are split 45/5 (stratified by action:
group `--val-group` of 10 validates, the rest trains); the frame encoder (CAE, standardizer, K-means, BPE) is
fitted on the 45 training episodes only, the seq2seq variant is trained on them with early stopping on the 5
validation episodes, and the bundle is written atomically (robocap_captioner.model_bundle.save_bundle) with its
provenance (dataset seed and manifest sha256, split, seeds, configs, training history, library versions),
its validation metrics and, with `--fresh N`, the metrics on N freshly generated episodes (another seed,
never seen). `--variant all` writes one bundle per variant under BUNDLE_DIR/<variant>.

Errors in the arguments print one line `error: --option: problem; fix` and exit 2.
"""

from __future__ import annotations

import argparse
import hashlib
import platform
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any, Final, NoReturn

import torch

from robocap_captioner.experiment import (
    CaptionedSet,
    ExperimentConfig,
    caption_and_score,
    fit_deployment_segmenter,
    golden_caption,
    train_deployment_model,
    train_validation_split,
)
from robocap_captioner.seq2seq import VARIANTS
from robocap_msgs_py.cli import OneLineParser as Parser
from robocap_msgs_py.cli import fail, int_option

DEFAULT_VARIANT: Final[str] = "implicit"
"""The variant shipped as the default bundle (the best fully-correct rate in the 10-fold evaluation)."""
DEFAULT_FRESH_SEED: Final[int] = 1000
"""Seed of the fresh test episodes (the paper-sized dataset uses seed 0)."""


class CliError(Exception):
    """A user mistake: `option` is the argument at fault, `message` says what is wrong and how to fix it."""

    def __init__(self, option: str, message: str) -> None:
        self.option = option
        self.message = message
        super().__init__(f"{option}: {message}")


def k_option(text: str) -> int | None:
    """argparse type of --k: an integer >= 2 or 'elbow'."""
    if text == "elbow":
        return None
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or 'elbow', got {text!r}") from None
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be >= 2 or 'elbow', got {value}")
    return value


_OPTION_OF_FIELD: Final[dict[str, str]] = {
    "k": "--k", "bpe_merges": "--bpe-merges", "cae_epochs": "--cae-epochs", "cae_max_train_images": "--cae-images",
    "hidden_size": "--hidden-size", "embedding_dim": "--hidden-size", "max_epochs": "--max-epochs",
    "patience": "--patience", "beam_size": "--beam-size", "seed": "--seed", "n_folds": "--folds",
    "fold_seed": "--fold-seed", "variants": "--variant",
}


def config_error(e: ValueError) -> NoReturn:
    """Report an ExperimentConfig ValueError ('field: problem') under its command-line option."""
    field, _, rest = str(e).partition(": ")
    option = _OPTION_OF_FIELD.get(field)
    fail(f"{option}: {rest}" if option else str(e))


def add_experiment_options(p: argparse.ArgumentParser) -> None:
    """Options shared by train and evaluate that map onto ExperimentConfig fields (defaults: its defaults)."""
    d = ExperimentConfig()
    g = p.add_argument_group("model and training (defaults: the paper's values and our speed settings)")
    g.add_argument("--seed", type=int_option(0), default=d.seed, help="segmenter and trainer seed")
    g.add_argument("--k", type=k_option, default=d.k, help="K-means classes, or 'elbow'")
    g.add_argument("--bpe-merges", type=int_option(0), default=d.bpe_merges, help="BPE merge operations")
    g.add_argument("--cae-epochs", type=int_option(1), default=d.cae_epochs, help="CAE training epochs")
    g.add_argument("--cae-images", type=int_option(1), default=d.cae_max_train_images,
                   help="CAE training images (a seeded subsample of the training frames)")
    g.add_argument("--hidden-size", type=int_option(1), default=d.hidden_size,
                   help="LSTM units (and embedding size)")
    g.add_argument("--max-epochs", type=int_option(1), default=d.max_epochs, help="most seq2seq epochs")
    g.add_argument("--patience", type=int_option(1), default=d.patience,
                   help="early stopping: epochs without a validation-loss improvement")
    g.add_argument("--beam-size", type=int_option(1), default=d.beam_size, help="beam width (1 = greedy)")


def experiment_config(args: argparse.Namespace, variants: Sequence[str], **more: Any) -> ExperimentConfig:
    """ExperimentConfig from parsed options (errors are reported under their option and exit 2)."""
    try:
        return ExperimentConfig(
            variants=tuple(variants), seed=args.seed, k=args.k, bpe_merges=args.bpe_merges,
            cae_epochs=args.cae_epochs, cae_max_train_images=args.cae_images, hidden_size=args.hidden_size,
            embedding_dim=args.hidden_size, max_epochs=args.max_epochs, patience=args.patience,
            beam_size=args.beam_size, **more)
    except ValueError as e:
        config_error(e)


def add_dataset_options(p: argparse.ArgumentParser, bags: bool = False) -> None:
    g = p.add_argument_group("data")
    src = g.add_mutually_exclusive_group()
    src.add_argument("--dataset", metavar="DIR", default=None, help="a dataset written by generate_dataset")
    src.add_argument("--generate", metavar="N", type=int_option(5), default=None,
                     help="simulate N episodes (a multiple of 5) with --dataset-seed instead")
    g.add_argument("--dataset-seed", type=int_option(0), default=0, help="generator seed for --generate")
    if bags:
        src.add_argument("--bag", metavar="BAG", nargs="+", default=None,
                         help="rosbag2 bags of a robot; actions and references come from --captions "
                              "(see src/robocap_data/BAGS.md)")
        g.add_argument("--captions", metavar="CSV", default=None, help="with --bag: the captions CSV")
        g.add_argument("--topic-map", metavar="FROM:=TO", nargs="*", default=[], help="with --bag: topic renames")
        g.add_argument("--joint-map", metavar="FROM:=TO", nargs="*", default=[], help="with --bag: joint renames")


def dataset_from_bags(args: argparse.Namespace, out: Path) -> Any:
    """The standard dataset made from `--bag` and `--captions` (robocap_data.bags.ingest), loaded."""
    from robocap_data.bags.ingest import bags_to_dataset
    from robocap_data.bags.io import BagError

    if not args.captions:
        raise CliError("--captions",
                       "required with --bag: a CSV of bag,start,end,caption rows (src/robocap_data/BAGS.md)")
    try:
        bags_to_dataset(args.bag, args.captions, out, topic_map=args.topic_map, joint_map=args.joint_map)
    except (BagError, ValueError) as e:
        first, *rest = str(e).splitlines() or [""]
        raise CliError("--bag" if isinstance(e, BagError) else "--captions",
                       first + (f" (+{len(rest)} more: {'; '.join(rest)})" if rest else "")) from None
    return load_dataset_dir(out, "--bag")


def load_dataset_dir(path: str | Path, option: str = "--dataset") -> Any:
    """Load and validate a dataset; a missing or invalid one raises CliError naming `option`."""
    from robocap_data.dataset import DatasetError, load_dataset

    p = Path(path)
    if not p.is_dir():
        raise CliError(option, f"{p} is not a directory; generate one with `python -m robocap_sim.generate_dataset "
                               f"--episodes 50 --seed 0 --out {p}` or pass --generate 50")
    if not (p / "manifest.json").is_file():
        raise CliError(option, f"{p} has no manifest.json, so it is not a dataset; generate one with "
                               f"`python -m robocap_sim.generate_dataset --out DIR`")
    try:
        return load_dataset(p)
    except DatasetError as e:
        raise CliError(option, str(e)) from None


def generate_dataset(out: Path, episodes: int, seed: int, progress: bool, option: str = "--generate") -> Any:
    """Simulate a dataset into `out` (replaced if it holds one) and load it (robocap_captioner.simulated_data)."""
    from robocap_captioner.simulated_data import SimulatorMissing, simulate_dataset

    try:
        simulate_dataset(out, episodes, seed, progress)
    except SimulatorMissing as e:
        raise CliError(option, str(e)) from None
    except ValueError as e:
        raise CliError(option, str(e).partition(": ")[2] or str(e)) from None
    return load_dataset_dir(out, option)


def manifest_sha256(dataset: Any) -> str:
    """sha256 of the dataset's manifest.json bytes (it lists every episode file's sha256)."""
    return hashlib.sha256((Path(dataset.path) / "manifest.json").read_bytes()).hexdigest()


def git_commit(path: Path) -> str | None:
    """The source checkout's git commit, if there is one."""
    try:
        out = subprocess.run(["git", "-C", str(path), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def cpu_model() -> str:
    """The CPU's model name: training (and the simulator's episodes) is bitwise reproducible on one CPU model, not
    across models, so a bundle records where it was made."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.partition(":")[2].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into KeyboardInterrupt so temporary directories are cleaned up on kill too."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def flat_metrics(prefix: str, metrics: dict[str, float]) -> dict[str, float]:
    return {f"{prefix}{k}": float(v) for k, v in metrics.items() if k not in ("n", "n_with_object")}


def _pct(value: float | None, digits: int = 0) -> str:
    return "n/a" if value is None or value != value else f"{value:.{digits}f}"


def summary_line(name: str, m: dict[str, Any]) -> str:
    """One line of the main figures of a metrics dict (score_captions keys)."""
    return (f"{name}: BLEU-4 {_pct(m['paper_bleu4'], 1)} (paper protocol) / {_pct(m['corpus_bleu4'], 1)} (corpus), "
            f"action {_pct(m['action_accuracy'])}%, object {_pct(m['object_accuracy'])}%, "
            f"place {_pct(m['place_accuracy'])}%, fully correct {_pct(m['fully_correct'])}% of {int(m['n'])}")


# ----------------------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="train", description=(__doc__ or "").split("\n\n")[0],
               formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_dataset_options(p, bags=True)
    p.add_argument("--out", required=True, metavar="BUNDLE_DIR", help="bundle directory to write (replaced)")
    p.add_argument("--variant", choices=[*VARIANTS, "all"], default=DEFAULT_VARIANT,
                   help="captioner variant; 'all' writes BUNDLE_DIR/<variant> for each")
    p.add_argument("--val-group", type=int_option(0), default=0,
                   help="which of the 10 stratified groups validates (the rest trains)")
    p.add_argument("--split-seed", type=int_option(0), default=0, help="seed of the stratified split")
    p.add_argument("--fresh", metavar="N", type=int_option(0), default=0,
                   help="also score the bundle on N freshly simulated episodes (a multiple of 5)")
    p.add_argument("--fresh-seed", type=int_option(0), default=DEFAULT_FRESH_SEED,
                   help="generator seed of the fresh episodes")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    add_experiment_options(p)
    return p


def _check_args(args: argparse.Namespace) -> None:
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
    if args.k is None:
        raise CliError("--k", "a deployment model needs a fixed k; pass the evaluation's elbow choice or 150")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError("--out", f"{out} exists and is not a directory; choose another path")


def train_bundles(args: argparse.Namespace, dataset: Any, fresh: Any | None,
                  saving: list[tuple[Path, bytes | None]] | None = None) -> list[tuple[Path, str]]:
    """Fit, train, score and save; returns (bundle path, summary) per variant. Before each save, the path and
    the manifest bytes there (None if none) are appended to `saving`, so an interrupted run can tell what it wrote."""
    from robocap_captioner.model_bundle import save_bundle

    variants = list(VARIANTS) if args.variant == "all" else [args.variant]
    config = experiment_config(args, variants)
    progress = not args.quiet
    if len(dataset.episodes) < 10:
        raise CliError("--dataset", f"{len(dataset.episodes)} episodes are too few for a 10-group split; "
                                    "use at least 10 (the paper has 50)")
    train_ids, val_ids = train_validation_split(dataset, 10, args.split_seed, args.val_group)
    seg = fit_deployment_segmenter(dataset, train_ids, config, progress=progress)
    val_eps = [dataset.episodes[i] for i in val_ids]
    out: list[tuple[Path, str]] = []
    for variant in variants:
        trained = train_deployment_model(dataset, train_ids, val_ids, seg.encoder, variant, config, progress)
        val: CaptionedSet = caption_and_score(trained.model, trained.vocab, seg.encoder, val_eps, config.beam_size,
                                              config.length_penalty)
        metrics: dict[str, Any] = flat_metrics("val_", val.metrics)
        lines = [summary_line(f"{variant} validation", val.metrics)]
        fresh_set: CaptionedSet | None = None
        if fresh is not None:
            fresh_set = caption_and_score(trained.model, trained.vocab, seg.encoder, list(fresh.episodes),
                                          config.beam_size, config.length_penalty)
            metrics.update(flat_metrics("fresh_", fresh_set.metrics))
            lines.append(summary_line(f"{variant} fresh seed {fresh.manifest.seed}", fresh_set.metrics))
        from robocap_data.dataset import episodes_sha256

        provenance: dict[str, Any] = {
            "dataset_seed": int(dataset.manifest.seed) if dataset.manifest.seed is not None else -1,
            "fold": -1,
            "train_seed": config.seed,
            "dataset_manifest_sha256": manifest_sha256(dataset),
            "dataset_episodes_sha256": episodes_sha256(dataset.manifest),
            "dataset_episodes": len(dataset.episodes),
            "split": {"scheme": f"stratified 10 groups, seed {args.split_seed}, group {args.val_group} validates",
                      "split_seed": args.split_seed, "val_group": args.val_group, "train": list(train_ids),
                      "validation": list(val_ids)},
            "experiment_config": replace(config, variants=(variant,)).to_dict(),
            "train_config": config.train_config(config.seed).to_dict(),
            "train_history": trained.history.to_dict(),
            "segmenter_fit": seg.report.to_dict(),
            "seconds": {"segmenter": seg.seconds, "seq2seq": trained.seconds},
            "validation": val.to_dict(),
            "golden": golden_caption(trained.model, trained.vocab, seg.encoder, config.beam_size),
            "git_commit": git_commit(Path(__file__).resolve().parent),
            "command": ["train", *getattr(args, "argv", [])],
            "torch_threads": torch.get_num_threads(),
            "cpu": cpu_model(),
        }
        if fresh is not None and fresh_set is not None:
            provenance["fresh"] = {"dataset_seed": fresh.manifest.seed, "num_episodes": len(fresh.episodes),
                                   "dataset_manifest_sha256": manifest_sha256(fresh), **fresh_set.to_dict()}
        path = Path(args.out) / variant if args.variant == "all" else Path(args.out)
        if saving is not None:
            manifest = path / "manifest.json"
            saving.append((path, manifest.read_bytes() if manifest.is_file() else None))
        save_bundle(path, trained.model, trained.vocab, seg.encoder, provenance, metrics)
        out.append((path, "\n".join(lines)))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point: 0 ok, 2 bad arguments or input, 130 interrupted."""
    arg_list = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(arg_list)
    args.argv = arg_list
    torch.set_num_threads(1)
    start = time.perf_counter()
    saving: list[tuple[Path, bytes | None]] = []
    try:
        with sigterm_as_interrupt(), tempfile.TemporaryDirectory(prefix="robocap-train-") as tmp:
            _check_args(args)
            if args.dataset is not None:
                dataset = load_dataset_dir(args.dataset)
            elif args.bag is not None:
                dataset = dataset_from_bags(args, Path(tmp) / "from_bags")
            else:
                dataset = generate_dataset(Path(tmp) / "dataset", args.generate, args.dataset_seed, not args.quiet)
            fresh = None
            if args.fresh:
                fresh = generate_dataset(Path(tmp) / "fresh", args.fresh, args.fresh_seed, not args.quiet, "--fresh")
            results = train_bundles(args, dataset, fresh, saving)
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
