"""`make verify-bundle`: retrain a bundle from the recipe in its own manifest and compare the metrics it recorded.

    verify_bundle [--bundle DIR] [--dataset DIR] [--json OUT]

Run it before changing the shipped bundle or the training code. It regenerates the bundle's dataset (same
episodes count and generator seed; or uses `--dataset` when that holds the very same episodes), retrains with the
recorded split, seeds and configuration, scores validation and fresh episodes the same way, prints the reproduced
metrics beside the recorded ones and exits 1 on a mismatch (0 when every metric matches).

Accuracies are counts over a few episodes, so they must match exactly; BLEU may move by `--bleu-tolerance` points
(training is bitwise deterministic on one machine, but another CPU's float kernels can shift a caption's n-grams).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robocap_msgs_py.cli import OneLineParser, fail
from robocap_msgs_py.config import ConfigError
from robocap_msgs_py.files import atomic_write_json, sha256_file
from robocap_msgs_py.provenance import cpu_model

EXACT_METRICS = ("fully_correct", "action_accuracy", "object_accuracy", "place_accuracy")
BLEU_METRICS = ("paper_bleu4", "corpus_bleu4")


@dataclass(frozen=True)
class MetricCheck:
    """One recorded metric and its reproduction."""

    name: str
    recorded: float
    reproduced: float | None
    tolerance: float

    @property
    def ok(self) -> bool:
        return self.reproduced is not None and abs(self.reproduced - self.recorded) <= self.tolerance


def recipe_arguments(provenance: dict[str, Any]) -> list[str]:
    """The `train` options that rebuild a bundle from its provenance (everything but the data and --out): its
    experiment config (either layout, see read_experiment_config) as every option of `train`, the split and the
    fresh set. ConfigError when the recorded config is not one `train` can be given."""
    from robocap_captioner import train
    from robocap_captioner.experiment import read_experiment_config

    config = read_experiment_config(provenance["experiment_config"])
    slot_variant = provenance.get("slot_variant")  # a slot-classifier bundle: its config's variants are unused
    if slot_variant is None and len(config.variants) != 1:
        raise ConfigError("variants", f"a bundle holds one variant, its recipe names {list(config.variants)}")
    split = provenance["split"]
    _, table = train.build_parser()
    args = ["--variant", str(slot_variant or config.variants[0]), "--split-seed", str(split["split_seed"]),
            "--val-group", str(split["val_group"]), *table.argv(config)]
    fresh = provenance.get("fresh")
    if fresh:
        args += ["--fresh", str(fresh["num_episodes"]), "--fresh-seed", str(fresh["dataset_seed"])]
    return args


def compare(recorded: dict[str, Any], reproduced: dict[str, Any], bleu_tolerance: float) -> list[MetricCheck]:
    """Every validation and fresh metric of EXACT_METRICS and BLEU_METRICS the recorded bundle has."""
    checks = []
    for prefix in ("val_", "fresh_"):
        for name, tolerance in [*((m, 0.0) for m in EXACT_METRICS), *((m, bleu_tolerance) for m in BLEU_METRICS)]:
            key = prefix + name
            if key in recorded:
                value = reproduced.get(key)
                checks.append(MetricCheck(key, float(recorded[key]), None if value is None else float(value),
                                          tolerance))
    return checks


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="verify_bundle", description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--bundle", metavar="DIR", default="", help="bundle to verify (default: the shipped one)")
    p.add_argument("--dataset", metavar="DIR", default="",
                   help="its training dataset, if at hand (must hold the same episodes; default: regenerate)")
    p.add_argument("--bleu-tolerance", type=float, default=0.5, help="BLEU points a metric may move (default 0.5)")
    p.add_argument("--json", metavar="OUT", default="", help="also write the comparison as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """0: every metric reproduced; 1: a mismatch; 2: bad arguments or bundle."""
    from robocap_captioner import train
    from robocap_captioner.cli_common import CliError, load_dataset_dir
    from robocap_captioner.model_bundle import SEQ2SEQ_FILE, SLOT_MODEL_FILE, load_bundle
    from robocap_data.bundle import BundleError, default_bundle_path
    from robocap_data.dataset import episodes_sha256

    args = build_parser().parse_args(argv)
    bundle_path = Path(args.bundle) if args.bundle else default_bundle_path()
    try:
        shipped = load_bundle(bundle_path)
    except BundleError as e:
        fail(f"--bundle: {e}")
    prov = shipped.provenance
    for key in ("experiment_config", "split", "dataset_episodes", "dataset_episodes_sha256"):
        if key not in prov:
            fail(f"--bundle: {bundle_path} has no provenance.{key}; it was not written by `train` and has no recipe")
    try:
        recipe = recipe_arguments(prov)
    except ConfigError as e:
        fail(f"--bundle: {bundle_path}: provenance.experiment_config.{e}; it is not a recipe `train` can replay")
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="robocap-verify-") as tmp:
        data_args = ["--generate", str(prov["dataset_episodes"]), "--dataset-seed", str(prov["dataset_seed"]),
                     "--generate-mode", str(prov.get("dataset_mode", "isolated"))]
        if args.dataset:
            try:
                digest = episodes_sha256(load_dataset_dir(args.dataset).manifest)
            except CliError as e:
                fail(f"--dataset: {e.message}")
            if digest != prov["dataset_episodes_sha256"]:
                fail(f"--dataset: {args.dataset} holds other episodes than the bundle was trained on "
                     f"(episodes digest {digest[:12]} != {prov['dataset_episodes_sha256'][:12]}); leave it out "
                     "to regenerate them")
            data_args = ["--dataset", args.dataset]
        out = Path(tmp) / "retrained"
        command = [*data_args, "--out", str(out), *recipe, *(["--quiet"] if args.quiet else [])]
        print("retraining: train " + " ".join(command), flush=True)
        status = train.main(command)
        if status != 0:
            return status
        again = load_bundle(out)
        same_data = again.provenance["dataset_episodes_sha256"] == prov["dataset_episodes_sha256"]
        weights = SLOT_MODEL_FILE if "slot_variant" in prov else SEQ2SEQ_FILE
        same_weights = sha256_file(out / weights) == sha256_file(bundle_path / weights)
        checks = compare(shipped.metrics, again.metrics, args.bleu_tolerance)
    seconds = time.perf_counter() - started

    print(f"\n{'metric':<24} {'recorded':>9} {'reproduced':>11}  ok")
    for c in checks:
        value = "missing" if c.reproduced is None else f"{c.reproduced:.2f}"
        print(f"{c.name:<24} {c.recorded:>9.2f} {value:>11}  {'yes' if c.ok else 'NO'}")
    recorded_cpu = str(prov.get("cpu", "not recorded"))
    print(f"same episodes: {'yes' if same_data else 'NO'}; bit-identical weights: "
          f"{'yes' if same_weights else 'no'}; {seconds:.0f} s")
    if not same_data:
        print(f"the simulator made other episodes than the bundle was trained on: the simulator changed, or this CPU "
              f"({cpu_model()}) differs from the bundle's ({recorded_cpu}) and its floating point gives other "
              "bits; retrain the bundle (`make train`) and ship it")
    ok = same_data and bool(checks) and all(c.ok for c in checks)
    if args.json:
        atomic_write_json(Path(args.json), {
            "bundle": str(bundle_path), "ok": ok, "same_episodes": same_data, "same_weights": same_weights,
            "seconds": round(seconds, 1),
            "metrics": [{"name": c.name, "recorded": c.recorded, "reproduced": c.reproduced,
                         "tolerance": c.tolerance, "ok": c.ok} for c in checks]})
    print("verify-bundle: " + ("the recorded metrics are reproduced" if ok else "MISMATCH"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
