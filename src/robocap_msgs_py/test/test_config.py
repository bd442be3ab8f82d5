"""robocap_msgs_py.config: declarations, validation, dicts, migrations, paths and command-line options, proven
on copies of robocap's configs (config_samples)."""

import argparse
import dataclasses
import json
import pickle
from dataclasses import dataclass
from typing import Any

import pytest
from config_samples import (
    FLAT_EXPERIMENT,
    TRAIN_ALIASES,
    VARIANTS,
    AssemblySample,
    BoundarySample,
    BPESample,
    CAESample,
    CaptionerSample,
    EncoderSample,
    ExperimentSample,
    KMeansSample,
    SegmenterNodeSample,
    SimNodeSample,
    TrainSample,
)

from robocap_msgs_py.config import (
    REQUIRED,
    ConfigError,
    OptionTable,
    add_options,
    attached,
    fields_of,
    from_dict,
    get_path,
    group,
    groups_of,
    moved,
    replace_path,
    setting,
    to_dict,
    validate,
)

# Declarations -------------------------------------------------------------------------------------------


def test_every_sample_builds_with_its_defaults() -> None:
    for cls in (AssemblySample, BoundarySample, SegmenterNodeSample, SimNodeSample, CAESample, KMeansSample,
                BPESample, EncoderSample, CaptionerSample, TrainSample, ExperimentSample):
        assert dataclasses.is_dataclass(cls())


def test_fields_of_walks_groups_with_paths_names_and_the_factories_defaults() -> None:
    infos = {i.path: i for i in fields_of(ExperimentSample)}
    cae_epochs = infos["encoder.cae.epochs"]
    assert cae_epochs.name == "cae.epochs"  # encoder is flattened, cae is not
    assert cae_epochs.attr == "epochs"
    assert cae_epochs.owner is CAESample
    assert cae_epochs.type is int
    assert cae_epochs.default == 8 and CAESample().epochs == 20  # the experiment's own default, declared once
    assert infos["train.learning_rate"].name == "learning_rate"
    assert infos["captioner.hidden_size"].name == "captioner.hidden_size"
    assert infos["encoder.kmeans.k"].spec.none_means == "elbow"
    assert list(infos)[:4] == ["variants", "n_folds", "seed", "encoder.cae.embedding_dim"]
    assert [g.path for g in groups_of(ExperimentSample)] == [
        "encoder", "encoder.cae", "encoder.kmeans", "encoder.bpe", "captioner", "train"]
    assert {i.name for i in fields_of(SegmenterNodeSample)} >= {"hold_time_s", "reorder_window_s", "model"}


def test_a_field_without_setting_or_of_an_unsupported_type_is_refused_when_used() -> None:
    @dataclass(frozen=True)
    class Bare:
        x: int = 1

    @dataclass(frozen=True)
    class Odd:
        x: frozenset = setting(frozenset(), "a set")  # type: ignore[type-arg]

    with pytest.raises(TypeError, match=r"Bare.x: declare it with setting\(\) or group\(\)"):
        fields_of(Bare)
    with pytest.raises(TypeError, match=r"Odd.x: type .* is not supported"):
        fields_of(Odd)
    with pytest.raises(TypeError, match="help must say"):
        setting(1, " ")
    with pytest.raises(TypeError, match="is empty"):
        setting(1, "x", range=(2, 1))
    with pytest.raises(TypeError, match="finite numbers"):
        setting(1.0, "x", range=(0.0, float("inf")))


# Validation ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("make", "path", "problem"), [
    (lambda: CAESample(epochs=0), "epochs", "must be an integer in [1, 10000], got 0"),
    (lambda: CAESample(epochs=True), "epochs", "must be an integer in [1, 10000], got True"),  # bool is no int
    (lambda: CAESample(epochs=2.0),  # type: ignore[arg-type]
     "epochs", "must be an integer in [1, 10000], got 2.0"),
    (lambda: CAESample(histogram_weight=float("nan")), "histogram_weight", "must be a number in [0, 100], got nan"),
    (lambda: CAESample(histogram_weight=10**400), "histogram_weight",
     f"must be a number in [0, 100], got {10**400!r}"),
    (lambda: CAESample(histogram_weight="1"),  # type: ignore[arg-type]
     "histogram_weight", "must be a number in [0, 100], got '1'"),
    (lambda: CAESample(learning_rate=0.0), "learning_rate", "must be a number in (0, 1], got 0.0"),  # open end
    (lambda: CAESample(learning_rate=1.0000001), "learning_rate", "must be a number in (0, 1], got 1.0000001"),
    (lambda: CaptionerSample(dropout=1.0), "dropout", "must be a number in [0, 1), got 1.0"),
    (lambda: CAESample(input_downsample=3), "input_downsample", "must be one of 1, 2, 4, 8, got 3"),
    (lambda: CAESample(channels=(8, 0)), "channels[1]", "must be an integer in [1, 512], got 0"),
    (lambda: CAESample(channels=8),  # type: ignore[arg-type]
     "channels", "must be a list of integers, each in [1, 512], got 8"),
    (lambda: CAESample(channels="8"),  # type: ignore[arg-type]
     "channels", "must be a list of integers, each in [1, 512], got '8'"),
    (lambda: KMeansSample(k=1), "k", "must be an integer in [2, 100000], or None ('elbow'), got 1"),
    (lambda: BoundarySample(joint_tolerance=0.0), "joint_tolerance", "must be a number > 0, got 0.0"),
    (lambda: BoundarySample(min_action_frames=0), "min_action_frames", "must be an integer >= 1, got 0"),
    (lambda: SegmenterNodeSample(model=None),  # type: ignore[arg-type]
     "model", "must be a string, got None"),
    (lambda: SegmenterNodeSample(use_boundary_topic=1),  # type: ignore[arg-type]
     "use_boundary_topic", "must be true or false, got 1"),
    (lambda: SimNodeSample(action_mix=(1.0, 2.0)),  # type: ignore[arg-type]
     "action_mix",
     "must be a list of 5 numbers, each >= 0, got 2 items: [1, 2]"),
    (lambda: ExperimentSample(variants=("vanilla", "best")), "variants[1]",
     "must be one of 'vanilla', 'explicit', 'implicit', 'hybrid', got 'best'"),
    (lambda: ExperimentSample(encoder=CAESample()),  # type: ignore[arg-type]
     "encoder", "must be an instance of EncoderSample, got CAESample"),
    # cross-field rules, by hand in __post_init__
    (lambda: BoundarySample(hold_time_s=50.0, max_action_s=40.0), "max_action_s",
     "must exceed hold_time_s (50), got 40"),
    (lambda: ExperimentSample(variants=()), "variants", f"must name at least one of {list(VARIANTS)}"),
])
def test_validation_names_the_field_and_the_problem(make, path: str, problem: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError) as info:
        make()
    assert (info.value.path, info.value.problem) == (path, problem)
    assert str(info.value) == f"{path}: {problem}"
    assert isinstance(info.value, ValueError)


def test_validation_converts_ints_to_floats_and_lists_to_tuples() -> None:
    config = SimNodeSample(speed_factor=2, action_mix=[1, 0, 0, 0, 0], retries=[3])  # type: ignore[arg-type]
    assert type(config.speed_factor) is float and config.speed_factor == 2.0
    assert config.action_mix == (1.0, 0.0, 0.0, 0.0, 0.0) and all(type(v) is float for v in config.action_mix)
    assert config.retries == (3,)
    assert config == SimNodeSample(speed_factor=2.0, action_mix=(1.0, 0.0, 0.0, 0.0, 0.0), retries=(3,))
    assert KMeansSample(k=None).k is None
    default = CAESample()
    assert CAESample(channels=default.channels).channels is default.channels  # unchanged values stay the same


def test_validate_can_be_called_on_a_plain_config_and_range_ends_are_inclusive() -> None:
    assert BoundarySample(hold_time_s=0.1).hold_time_s == 0.1
    assert BoundarySample(hold_time_s=60.0, max_action_s=61.0).hold_time_s == 60.0
    config = BoundarySample()
    object.__setattr__(config, "hold_time_s", 0.0)
    with pytest.raises(ConfigError, match=r"hold_time_s: must be a number in \[0.1, 60\], got 0.0"):
        validate(config)


def test_config_error_pickles_and_nests() -> None:
    error = ConfigError("epochs", "must be an integer >= 1, got 0")
    again = pickle.loads(pickle.dumps(error))
    assert (again.path, again.problem, str(again)) == (error.path, error.problem, str(error))
    assert str(error.under("encoder.cae.")) == "encoder.cae.epochs: must be an integer >= 1, got 0"
    assert str(ConfigError("", "bad").under("encoder")) == "encoder: bad"


# Dicts, migrations, paths -------------------------------------------------------------------------------


def test_to_dict_from_dict_round_trip_through_json() -> None:
    config = replace_path(ExperimentSample(), {
        "variants": ("hybrid",), "encoder.cae.channels": (8, 8), "encoder.kmeans.k": None,
        "captioner.dropout": 0.25, "train.learning_rate": 3e-4, "train.group_references": False})
    data = to_dict(config)
    assert data["encoder"]["cae"]["channels"] == [8, 8]
    assert data["encoder"]["kmeans"]["k"] is None
    assert data["train"]["learning_rate"] == 3e-4
    assert from_dict(ExperimentSample, json.loads(json.dumps(data))) == config
    assert from_dict(SimNodeSample, json.loads(json.dumps(to_dict(SimNodeSample())))) == SimNodeSample()


def test_from_dict_defaults_aliases_and_errors() -> None:
    assert from_dict(ExperimentSample, {}) == ExperimentSample()
    partial = from_dict(ExperimentSample, {"encoder": {"cae": {"epochs": 3}}})
    # missing keys of a group take the defaults of the group's factory, not of the nested class
    assert partial.encoder.cae == CAESample(epochs=3, max_train_images=1500)
    assert from_dict(BPESample, {"symbols": 50}) == BPESample(num_merges=50)  # the key alias, on read
    assert to_dict(BPESample(num_merges=50)) == {"num_merges": 50, "min_frequency": 2}
    with pytest.raises(ConfigError, match=r"^encoder\.cae\.epoch: unknown field of CAESample \(known: "
                                          r"embedding_dim, channels, "):
        from_dict(ExperimentSample, {"encoder": {"cae": {"epoch": 3}}})
    with pytest.raises(ConfigError, match=r"^encoder\.bpe\.num_merges: given twice \(also as 'symbols'\)$"):
        from_dict(ExperimentSample, {"encoder": {"bpe": {"num_merges": 1, "symbols": 2}}})
    with pytest.raises(ConfigError, match=r"^captioner: must be an object of CaptionerSample fields, got \[1\]$"):
        from_dict(ExperimentSample, {"captioner": [1]})
    with pytest.raises(ConfigError, match=r"^encoder\.cae\.target_downsample: must be >= input_downsample \(8\)"):
        from_dict(ExperimentSample, {"encoder": {"cae": {"input_downsample": 8}}})
    with pytest.raises(ConfigError, match=r"^train\.batch_size: must be an integer in \[1, 1000000\], got '64'$"):
        from_dict(ExperimentSample, {"train": {"batch_size": "64"}})


@dataclass(frozen=True)
class _Forgetful:
    """A config whose __post_init__ does not call validate(): what the library builds is validated anyway."""

    count: int = setting(1, "Count", range=(1, None))


@dataclass(frozen=True)
class _OldStyle:
    """A nested config not yet migrated: its plain ValueError is reported under the group's path."""

    rate: float = setting(1.0, "Rate")

    def __post_init__(self) -> None:
        if self.rate <= 0:
            raise ValueError(f"rate must be > 0, got {self.rate}")


@dataclass(frozen=True)
class _Holder:
    forgetful: _Forgetful = group(_Forgetful, "validated by the library")
    old: _OldStyle = group(_OldStyle, "raises ValueError")


def test_what_the_library_builds_is_validated_and_plain_value_errors_get_a_path() -> None:
    with pytest.raises(ConfigError, match=r"^forgetful\.count: must be an integer >= 1, got 0$"):
        from_dict(_Holder, {"forgetful": {"count": 0}})
    with pytest.raises(ConfigError, match=r"^forgetful\.count: must be an integer >= 1, got 0$"):
        replace_path(_Holder(), {"forgetful.count": 0})
    with pytest.raises(ConfigError, match=r"^old: rate must be > 0, got -1\.0$"):
        from_dict(_Holder, {"old": {"rate": -1.0}})
    with pytest.raises(ValueError, match=r"^rate must be > 0, got -1\.0$"):
        from_dict(_OldStyle, {"rate": -1.0})
    assert _Forgetful(count=0).count == 0  # built directly, nothing checks it: call validate() in __post_init__


def test_required_fields_must_be_given() -> None:
    @dataclass(frozen=True)
    class Sized:
        vocab_size: int = setting(REQUIRED, "Words, special tokens included", range=(5, None), derived=True)
        hidden: int = setting(4, "Units", range=(1, None))

        def __post_init__(self) -> None:
            validate(self)

    assert from_dict(Sized, {"vocab_size": 9}) == Sized(vocab_size=9)
    with pytest.raises(ConfigError, match=r"^vocab_size: missing \(it has no default\)$"):
        from_dict(Sized, {"hidden": 3})
    assert [i.default for i in fields_of(Sized)] == [dataclasses.MISSING, 4]


TODAYS_FLAT_EXPERIMENT = {  # robocap_captioner.experiment.ExperimentConfig().to_dict() of today, with changes
    "variants": ["vanilla", "implicit"], "n_folds": 5, "fold_seed": 0, "seed": 7, "k": None,
    "elbow_k_range": [10, 20, 30, 40], "kmeans_n_init": 2, "bpe_merges": 100, "bpe_min_frequency": 2,
    "cae_epochs": 8, "cae_max_train_images": 1500, "cae_histogram_weight": 16.0, "hidden_size": 128,
    "embedding_dim": 96, "dropout": 0.5, "batch_size": 64, "learning_rate": 0.001, "weight_decay": 1e-06,
    "max_epochs": 60, "patience": 10, "grad_clip_norm": 5.0, "group_references": True, "max_caption_length": 30,
    "beam_size": 5,
}


def test_a_migration_reads_the_old_flat_experiment_dict() -> None:
    old = dict(TODAYS_FLAT_EXPERIMENT)
    del old["fold_seed"]  # not in the sample
    config = from_dict(ExperimentSample, old, migrations=[FLAT_EXPERIMENT])
    assert config.variants == ("vanilla", "implicit") and config.n_folds == 5 and config.seed == 7
    assert config.encoder.kmeans == KMeansSample(k=None, k_range=(10, 20, 30, 40), n_init=2)
    assert config.encoder.bpe.num_merges == 100
    assert config.encoder.cae == CAESample(epochs=8, max_train_images=1500)
    assert (config.captioner.hidden_size, config.captioner.word_embedding_dim,
            config.captioner.token_embedding_dim) == (128, 96, 96)
    assert config.train.group_references is True
    assert old == {k: v for k, v in TODAYS_FLAT_EXPERIMENT.items() if k != "fold_seed"}  # input left alone
    # the new layout passes through the same migration unchanged
    assert from_dict(ExperimentSample, to_dict(config), migrations=[FLAT_EXPERIMENT]) == config
    with pytest.raises(ConfigError, match=r"^fold_seed: unknown field of ExperimentSample"):
        from_dict(ExperimentSample, TODAYS_FLAT_EXPERIMENT, migrations=[FLAT_EXPERIMENT])
    with pytest.raises(ConfigError, match=r"^encoder\.cae\.epochs: set twice: by 'cae_epochs'"):
        from_dict(ExperimentSample, {"cae_epochs": 3, "encoder": {"cae": {"epochs": 4}}},
                  migrations=[FLAT_EXPERIMENT])
    drop = moved({})
    assert from_dict(BPESample, {"num_merges": 3}, migrations=[drop, lambda d: {**d, "min_frequency": 5}]) == \
        BPESample(num_merges=3, min_frequency=5)


def test_replace_path_rebuilds_and_validates_the_nested_configs() -> None:
    base = ExperimentSample()
    changed = replace_path(base, {"encoder.cae.epochs": 3, "captioner.hidden_size": 64, "seed": 1})
    assert (changed.encoder.cae.epochs, changed.captioner.hidden_size, changed.seed) == (3, 64, 1)
    assert changed.encoder.kmeans is base.encoder.kmeans  # untouched groups are shared
    assert get_path(changed, "encoder.cae.epochs") == 3
    assert replace_path(base, {}) is base
    assert replace_path(base, {"captioner": CaptionerSample(hidden_size=8)}).captioner.hidden_size == 8
    cases: list[tuple[dict[str, Any], str]] = [
        ({"encoder.cae.epochs": 0}, "encoder.cae.epochs: must be an integer in [1, 10000], got 0"),
        ({"encoder.cae.epoch": 1}, "encoder.cae.epoch: unknown field of CAESample (known: "),
        ({"seed.x": 1}, "seed: is not a nested config (cannot set 'seed.x')"),
        ({"captioner": CaptionerSample(), "captioner.dropout": 0.1}, "captioner: set both as a whole and by"),
        ({"encoder.cae.input_downsample": 8}, "encoder.cae.target_downsample: must be >= input_downsample (8)"),
    ]
    for changes, line in cases:
        with pytest.raises(ConfigError) as info:
            replace_path(base, changes)
        assert str(info.value).startswith(line)


# Command line -------------------------------------------------------------------------------------------


def _options(**kwargs) -> tuple[argparse.ArgumentParser, OptionTable]:  # type: ignore[no-untyped-def]
    parser = argparse.ArgumentParser(prog="train")
    return parser, add_options(parser, ExperimentSample, **kwargs)


def test_options_are_named_from_the_paths_with_help_from_the_settings() -> None:
    parser, table = _options(aliases=TRAIN_ALIASES, title="model and training")
    flags = [o.flag for o in table.options]
    assert flags[:4] == ["--variant", "--folds", "--seed", "--cae-embedding-dim"]
    assert {"--cae-epochs", "--cae-images", "--k", "--kmeans-k-range", "--bpe-merges", "--hidden-size",
            "--captioner-dropout", "--learning-rate", "--cae-learning-rate", "--group-references"} <= set(flags)
    assert "--cae-seed" not in flags and "--captioner-input-dim" not in flags  # derived
    assert "--cae-max-train-images" not in flags and "--captioner-word-embedding-dim" not in flags  # aliased
    assert table.option_of["captioner.token_embedding_dim"] == "--hidden-size"
    text = " ".join(parser.format_help().split())
    assert "model and training:" in text
    assert "--cae-epochs N CAE training epochs; in [1, 10000]; default 8" in text
    assert "--learning-rate X Adam learning rate; in (0, 10]; default 0.001" in text
    assert "--k N|elbow K-means classes (paper: 150); in [2, 100000]; or 'elbow'; default 150" in text
    assert "--group-references, --no-group-references" in text
    assert "--cae-input-downsample {1,2,4,8}" in text


def test_build_applies_only_the_given_options_to_the_base() -> None:
    parser, table = _options(aliases=TRAIN_ALIASES)
    args = parser.parse_args(["--hidden-size", "100", "--k", "elbow", "--cae-epochs", "3", "--variant", "vanilla",
                              "hybrid", "--no-group-references", "--kmeans-k-range", "5", "6", "7",
                              "--learning-rate", "1e-4"])
    config = table.build(ExperimentSample, args)
    assert config.captioner == CaptionerSample(hidden_size=100, word_embedding_dim=100, token_embedding_dim=100)
    assert config.encoder.kmeans == KMeansSample(k=None, k_range=(5, 6, 7))
    assert (config.encoder.cae.epochs, config.encoder.cae.max_train_images) == (3, 1500)
    assert config.variants == ("vanilla", "hybrid") and config.train.group_references is False
    assert config.train.learning_rate == 1e-4
    base = replace_path(ExperimentSample(), {"seed": 9, "encoder.cae.epochs": 5})
    assert table.build(ExperimentSample, parser.parse_args([]), base) == base
    assert table.build(ExperimentSample, parser.parse_args(["--seed", "2"]), base).encoder.cae.epochs == 5
    with pytest.raises(TypeError, match="made for ExperimentSample"):
        table.build(CAESample, args)  # type: ignore[arg-type]


@pytest.mark.parametrize(("argv", "line"), [
    (["--cae-epochs", "0"], "error: --cae-epochs: must be an integer in [1, 10000], got 0"),
    (["--cae-images", "0"], "error: --cae-images: must be an integer in [1, 10000000], got 0"),
    (["--hidden-size", "0"], "error: --hidden-size: must be an integer in [1, 100000], got 0"),
    (["--variant"], f"error: --variant: must name at least one of {list(VARIANTS)}"),
    (["--variant", "vanilla", "best"], "error: --variant[1]: must be one of 'vanilla', 'explicit', 'implicit', "
                                       "'hybrid', got 'best'"),
    (["--cae-input-downsample", "8"], "error: --cae-target-downsample: must be >= input_downsample (8) and divide "
                                      "120 and 160, got 4"),
    (["--captioner-dropout", "1"], "error: --captioner-dropout: must be a number in [0, 1), got 1.0"),
    (["--kmeans-k-range", "3", "2", "1"], "error: --kmeans-k-range: must be >= 3 strictly increasing integers, "
                                          "got [3, 2, 1]"),
])
def test_a_bad_value_is_one_line_under_its_option(argv: list[str], line: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    parser, table = _options(aliases=TRAIN_ALIASES)
    args = parser.parse_args(argv)
    with pytest.raises(SystemExit) as exit_info:
        table.build(ExperimentSample, args)
    assert exit_info.value.code == 2
    assert capsys.readouterr().err == line + "\n"


def test_a_value_that_does_not_parse_is_an_argparse_error(capsys: pytest.CaptureFixture[str]) -> None:
    from robocap_msgs_py.cli import OneLineParser

    parser = OneLineParser(prog="train")
    add_options(parser, ExperimentSample, aliases=TRAIN_ALIASES)
    with pytest.raises(SystemExit):
        parser.parse_args(["--k", "many"])
    assert capsys.readouterr().err == ("error: --k: must be an integer in [2, 100000], or None ('elbow'), got 'many';"
                                       " run with --help for usage\n")


def test_argv_is_the_inverse_of_build() -> None:
    parser, table = _options(aliases=TRAIN_ALIASES)
    config = replace_path(ExperimentSample(), {
        "variants": ("implicit",), "seed": 3, "encoder.kmeans.k": None, "encoder.cae.channels": (4, 8),
        "encoder.cae.histogram_weight": 0.1 + 0.2, "captioner.hidden_size": 64, "captioner.word_embedding_dim": 64,
        "captioner.token_embedding_dim": 64, "train.group_references": False, "train.weight_decay": 1e-7})
    for changed_only in (False, True):
        argv = table.argv(config, changed_only=changed_only)
        assert table.build(ExperimentSample, parser.parse_args(argv)) == config
    assert table.argv(config, changed_only=True) == [
        "--variant", "implicit", "--seed=3", "--cae-channels", "4", "8", "--cae-histogram-weight=0.30000000000000004",
        "--k=elbow", "--hidden-size=64", "--weight-decay=1e-07", "--no-group-references"]
    assert table.argv(ExperimentSample(), changed_only=True) == []
    assert "--group-references" in table.argv(ExperimentSample())
    mixed = replace_path(config, {"captioner.word_embedding_dim": 32})
    with pytest.raises(ConfigError, match=r"^captioner\.word_embedding_dim: is 32 but captioner\.hidden_size is 64: "
                                          r"--hidden-size sets both"):
        table.argv(mixed)


def test_an_error_in_a_field_without_an_option_keeps_its_path(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    table = add_options(parser, ExperimentSample, only=["encoder.cae.input_downsample"])
    with pytest.raises(SystemExit):
        table.build(ExperimentSample, parser.parse_args(["--cae-input-downsample", "8"]))
    assert capsys.readouterr().err.startswith("error: encoder.cae.target_downsample: must be >= input_downsample (8)")


def test_only_prefix_and_bad_aliases() -> None:
    parser = argparse.ArgumentParser()
    table = add_options(parser, ExperimentSample, only=["seed", "encoder.cae"], prefix="exp.")
    assert [o.flag for o in table.options][:3] == ["--exp-seed", "--exp-cae-embedding-dim", "--exp-cae-channels"]
    assert all(o.paths[0] == "seed" or o.paths[0].startswith("encoder.cae.") for o in table.options)
    assert table.build(ExperimentSample, parser.parse_args(["--exp-cae-epochs=2"])).encoder.cae.epochs == 2
    bad: list[tuple[Any, str]] = [({"--x": ["nope"]}, "'nope' is not a field"),
                           ({"--x": ["encoder.cae.seed"]}, "derived=True"),
                           ({"--x": ["seed", "captioner.dropout"]}, "different types"),
                           ({"x": ["seed"]}, "must be an option"),
                           ({"--x": "seed"}, "must be an option")]
    for aliases, match in bad:
        with pytest.raises(TypeError, match=match):
            add_options(argparse.ArgumentParser(), ExperimentSample, aliases=aliases)


def test_attached_fields_travel_with_the_config_but_are_no_settings() -> None:
    @dataclass(frozen=True)
    class Run:
        speed: float = setting(1.0, "Speed", range=(0.0, None), open=(True, False))
        log_dir: Any = attached(None, "Where logs go")
        extra: Any = attached(help="Extra parameters per node", factory=dict)

        def __post_init__(self) -> None:
            validate(self)

    run = Run(log_dir="/tmp/x", extra={"sim": {"a": 1}})
    assert [i.path for i in fields_of(Run)] == ["speed"]
    assert to_dict(run) == {"speed": 1.0}
    changed = replace_path(run, {"speed": 2})
    assert (changed.speed, changed.log_dir, changed.extra) == (2.0, "/tmp/x", {"sim": {"a": 1}})
    parser = argparse.ArgumentParser()
    table = add_options(parser, Run)
    assert [o.flag for o in table.options] == ["--speed"]
    assert table.build(Run, parser.parse_args(["--speed", "3"]), run).log_dir == "/tmp/x"
    assert from_dict(Run, {"speed": 4}).extra == {}
    with pytest.raises(TypeError, match="a default or a factory"):
        attached(help="nothing")
    with pytest.raises(TypeError, match="help must say"):
        attached(None)
