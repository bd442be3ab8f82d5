"""What the offline captioner CLIs (train, evaluate, verify_bundle) share: the experiment's options, datasets from
a directory, the simulator or bags, one-line argument errors, SIGTERM as an interrupt, and metric summaries."""

from __future__ import annotations

import argparse
import hashlib
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Final

from robocap_captioner.experiment import ExperimentConfig
from robocap_data.stream.resample import IMAGE_TRANSPORTS
from robocap_msgs_py.cli import int_option
from robocap_msgs_py.config import OptionTable, add_options
from robocap_msgs_py.frame_layout import TWIST_SOURCES

DEFAULT_FRESH_SEED: Final[int] = 1000
"""Seed of the fresh test episodes (the paper-sized dataset uses seed 0)."""

EXPERIMENT_ALIASES: Final[dict[str, list[str]]] = {
    "--k": ["encoder.kmeans.k"],
    "--cae-images": ["encoder.cae.max_train_images"],
    "--bpe-merges": ["encoder.bpe.num_merges"],
    "--hidden-size": ["captioner.hidden_size", "captioner.word_embedding_dim", "captioner.token_embedding_dim"],
}
"""The options of ExperimentConfig fields whose names predate the generated ones (documented commands use them)."""


class CliError(Exception):
    """A user mistake: `option` is the argument at fault, `message` says what is wrong and how to fix it."""

    def __init__(self, option: str, message: str) -> None:
        self.option = option
        self.message = message
        super().__init__(f"{option}: {message}")


def add_experiment_options(p: argparse.ArgumentParser, *, folds: bool) -> OptionTable:
    """An option per ExperimentConfig field (`--cae-epochs`, `--learning-rate`, ..., and the older names of
    EXPERIMENT_ALIASES; `folds`: also `--folds` and `--fold-seed`), defaults and ranges from the configs. The
    variants are chosen by each CLI's own `--variant`."""
    only = ["seed", "encoder", "captioner", "train", "decode", *(["folds"] if folds else [])]
    aliases = {**EXPERIMENT_ALIASES, **({"--folds": ["folds.n_folds"]} if folds else {})}
    return add_options(p, ExperimentConfig, aliases=aliases, only=only,
                       title="model and training (defaults: the paper's values and our speed settings)")


GENERATE_MODES: Final[tuple[str, ...]] = ("isolated", "stream")
"""The simulator's dataset modes (robocap_sim.generate_dataset.MODES; repeated here so --help needs no simulator)."""


def add_dataset_options(p: argparse.ArgumentParser, bags: bool = False) -> None:
    g = p.add_argument_group("data")
    src = g.add_mutually_exclusive_group()
    src.add_argument("--dataset", metavar="DIR", default=None, help="a dataset written by generate_dataset")
    src.add_argument("--generate", metavar="N", type=int_option(5), default=None,
                     help="simulate N episodes (a multiple of 5) with --dataset-seed instead")
    g.add_argument("--dataset-seed", type=int_option(0), default=0, help="generator seed for --generate")
    g.add_argument("--generate-mode", choices=GENERATE_MODES, default="isolated",
                   help="with --generate: isolated episodes (the paper) or segments closed in continuous runs (stream)")
    if bags:
        src.add_argument("--bag", metavar="BAG", nargs="+", default=None,
                         help="rosbag2 bags of a robot; actions and references come from --captions "
                              "(see src/robocap_data/BAGS.md)")
        g.add_argument("--captions", metavar="CSV", default=None, help="with --bag: the captions CSV")
        g.add_argument("--topic-map", metavar="FROM:=TO", nargs="*", default=[], help="with --bag: topic renames")
        g.add_argument("--joint-map", metavar="FROM:=TO", nargs="*", default=[], help="with --bag: joint renames")
        g.add_argument("--twist-source", choices=TWIST_SOURCES, default=None,
                       help="with --bag: base velocity from the Twist or Odometry topic (default: Twist if present)")
        g.add_argument("--image-transport", choices=IMAGE_TRANSPORTS, default=None,
                       help="with --bag: raw Image or CompressedImage topic (default: raw if present)")
        from robocap_data.bags.ingest import add_resample_options

        add_resample_options(p)


def dataset_from_bags(args: argparse.Namespace, out: Path) -> Any:
    """The standard dataset made from `--bag` and `--captions` (robocap_data.bags.ingest), loaded."""
    from robocap_data.bags.ingest import bags_to_dataset, resample_config
    from robocap_data.bags.io import BagError

    if not args.captions:
        raise CliError("--captions",
                       "required with --bag: a CSV of bag,start,end,caption rows (src/robocap_data/BAGS.md)")
    try:
        bags_to_dataset(args.bag, args.captions, out, topic_map=args.topic_map, joint_map=args.joint_map,
                        twist_source=args.twist_source, image_transport=args.image_transport,
                        resample=resample_config(args))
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


def generate_dataset(out: Path, episodes: int, seed: int, progress: bool, option: str = "--generate",
                     mode: str = "isolated") -> Any:
    """Simulate a dataset into `out` (replaced if it holds one) and load it (robocap_captioner.simulated_data)."""
    from robocap_captioner.simulated_data import SimulatorMissing, simulate_dataset

    try:
        simulate_dataset(out, episodes, seed, progress, mode)
    except SimulatorMissing as e:
        raise CliError(option, str(e)) from None
    except ValueError as e:
        raise CliError(option, str(e).partition(": ")[2] or str(e)) from None
    return load_dataset_dir(out, option)


def manifest_sha256(dataset: Any) -> str:
    """sha256 of the dataset's manifest.json bytes (it lists every episode file's sha256)."""
    return hashlib.sha256((Path(dataset.path) / "manifest.json").read_bytes()).hexdigest()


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
