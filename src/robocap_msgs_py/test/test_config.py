"""robocap_msgs_py.config: declarations, validation, dicts, migrations, paths and command-line options, proven
on the toy greenhouse configs of config_samples."""

import argparse
import dataclasses
import json
import pickle
from dataclasses import dataclass
from typing import Any

import pytest
from config_samples import (
    CROPS,
    FLAT_SEASON,
    SEASON_ALIASES,
    ClimateSample,
    FrostGuardSample,
    GreenhouseNodeSample,
    HeaterSample,
    IrrigationNodeSample,
    LampSample,
    MistingSample,
    ScheduleSample,
    SeasonSample,
    VentSample,
    WateringSample,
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
    for cls in (MistingSample, FrostGuardSample, GreenhouseNodeSample, IrrigationNodeSample, HeaterSample,
                LampSample, VentSample, ClimateSample, WateringSample, ScheduleSample, SeasonSample):
        assert dataclasses.is_dataclass(cls())


def test_fields_of_walks_groups_with_paths_names_and_the_factories_defaults() -> None:
    infos = {i.path: i for i in fields_of(SeasonSample)}
    heater_minutes = infos["climate.heater.max_minutes"]
    assert heater_minutes.name == "heater.max_minutes"  # climate is flattened, heater is not
    assert heater_minutes.attr == "max_minutes"
    assert heater_minutes.owner is HeaterSample
    assert heater_minutes.type is int
    assert heater_minutes.default == 8 and HeaterSample().max_minutes == 20  # the factory's default, declared once
    assert infos["schedule.ramp_rate"].name == "ramp_rate"
    assert infos["watering.morning_ml"].name == "watering.morning_ml"
    assert infos["climate.lamps.hours"].spec.none_means == "daylight"
    assert list(infos)[:4] == ["crops", "bed_count", "year", "climate.heater.zones"]
    assert [g.path for g in groups_of(SeasonSample)] == [
        "climate", "climate.heater", "climate.lamps", "climate.vents", "watering", "schedule"]
    assert {i.name for i in fields_of(GreenhouseNodeSample)} >= {"confirm_s", "pulse_s", "site"}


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
    (lambda: HeaterSample(max_minutes=0), "max_minutes", "must be an integer in [1, 10000], got 0"),
    (lambda: HeaterSample(max_minutes=True), "max_minutes",
     "must be an integer in [1, 10000], got True"),  # bool is no int
    (lambda: HeaterSample(max_minutes=2.0),  # type: ignore[arg-type]
     "max_minutes", "must be an integer in [1, 10000], got 2.0"),
    (lambda: HeaterSample(boost=float("nan")), "boost", "must be a number in [0, 100], got nan"),
    (lambda: HeaterSample(boost=10**400), "boost", f"must be a number in [0, 100], got {10**400!r}"),
    (lambda: HeaterSample(boost="1"),  # type: ignore[arg-type]
     "boost", "must be a number in [0, 100], got '1'"),
    (lambda: HeaterSample(ramp_rate=0.0), "ramp_rate", "must be a number in (0, 1], got 0.0"),  # open end
    (lambda: HeaterSample(ramp_rate=1.0000001), "ramp_rate", "must be a number in (0, 1], got 1.0000001"),
    (lambda: WateringSample(runoff=1.0), "runoff", "must be a number in [0, 1), got 1.0"),
    (lambda: HeaterSample(sensor_step=4), "sensor_step", "must be one of 1, 2, 3, 6, got 4"),
    (lambda: HeaterSample(stages_w=(800, 0)), "stages_w[1]", "must be an integer in [1, 5000], got 0"),
    (lambda: HeaterSample(stages_w=8),  # type: ignore[arg-type]
     "stages_w", "must be a list of integers, each in [1, 5000], got 8"),
    (lambda: HeaterSample(stages_w="8"),  # type: ignore[arg-type]
     "stages_w", "must be a list of integers, each in [1, 5000], got '8'"),
    (lambda: LampSample(hours=1), "hours", "must be an integer in [2, 24], or None ('daylight'), got 1"),
    (lambda: FrostGuardSample(dew_margin=0.0), "dew_margin", "must be a number > 0, got 0.0"),
    (lambda: FrostGuardSample(min_cycles=0), "min_cycles", "must be an integer >= 1, got 0"),
    (lambda: GreenhouseNodeSample(site=None),  # type: ignore[arg-type]
     "site", "must be a string, got None"),
    (lambda: GreenhouseNodeSample(night_mode=1),  # type: ignore[arg-type]
     "night_mode", "must be true or false, got 1"),
    (lambda: IrrigationNodeSample(bed_shares=(1.0, 2.0)),  # type: ignore[arg-type]
     "bed_shares",
     "must be a list of 4 numbers, each >= 0, got 2 items: [1, 2]"),
    (lambda: SeasonSample(crops=("tomato", "cactus")), "crops[1]",
     "must be one of 'tomato', 'pepper', 'lettuce', 'basil', got 'cactus'"),
    (lambda: SeasonSample(climate=HeaterSample()),  # type: ignore[arg-type]
     "climate", "must be an instance of ClimateSample, got HeaterSample"),
    # cross-field rules, by hand in __post_init__
    (lambda: FrostGuardSample(confirm_s=50.0, max_run_s=40.0), "max_run_s",
     "must exceed confirm_s (50), got 40"),
    (lambda: SeasonSample(crops=()), "crops", f"must name at least one of {list(CROPS)}"),
    (lambda: SeasonSample(crops=("basil", "basil")), "crops", "duplicates in ['basil', 'basil']"),
])
def test_validation_names_the_field_and_the_problem(make, path: str, problem: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError) as info:
        make()
    assert (info.value.path, info.value.problem) == (path, problem)
    assert str(info.value) == f"{path}: {problem}"
    assert isinstance(info.value, ValueError)


def test_validation_converts_ints_to_floats_and_lists_to_tuples() -> None:
    config = IrrigationNodeSample(flow_rate=2, bed_shares=[1, 0, 0, 0], retry_minutes=[3])  # type: ignore[arg-type]
    assert type(config.flow_rate) is float and config.flow_rate == 2.0
    assert config.bed_shares == (1.0, 0.0, 0.0, 0.0) and all(type(v) is float for v in config.bed_shares)
    assert config.retry_minutes == (3,)
    assert config == IrrigationNodeSample(flow_rate=2.0, bed_shares=(1.0, 0.0, 0.0, 0.0), retry_minutes=(3,))
    assert LampSample(hours=None).hours is None
    default = HeaterSample()
    assert HeaterSample(stages_w=default.stages_w).stages_w is default.stages_w  # unchanged values stay the same


def test_validate_can_be_called_on_a_plain_config_and_range_ends_are_inclusive() -> None:
    assert FrostGuardSample(confirm_s=0.5).confirm_s == 0.5
    assert FrostGuardSample(confirm_s=90.0, max_run_s=91.0).confirm_s == 90.0
    config = FrostGuardSample()
    object.__setattr__(config, "confirm_s", 0.0)
    with pytest.raises(ConfigError, match=r"confirm_s: must be a number in \[0.5, 90\], got 0.0"):
        validate(config)


def test_config_error_pickles_and_nests() -> None:
    error = ConfigError("max_minutes", "must be an integer >= 1, got 0")
    again = pickle.loads(pickle.dumps(error))
    assert (again.path, again.problem, str(again)) == (error.path, error.problem, str(error))
    assert str(error.under("climate.heater.")) == "climate.heater.max_minutes: must be an integer >= 1, got 0"
    assert str(ConfigError("", "bad").under("climate")) == "climate: bad"


# Dicts, migrations, paths -------------------------------------------------------------------------------


def test_to_dict_from_dict_round_trip_through_json() -> None:
    config = replace_path(SeasonSample(), {
        "crops": ("basil",), "climate.heater.stages_w": (800, 800), "climate.lamps.hours": None,
        "watering.runoff": 0.25, "schedule.ramp_rate": 3e-4, "schedule.rotate_trays": False})
    data = to_dict(config)
    assert data["climate"]["heater"]["stages_w"] == [800, 800]
    assert data["climate"]["lamps"]["hours"] is None
    assert data["schedule"]["ramp_rate"] == 3e-4
    assert from_dict(SeasonSample, json.loads(json.dumps(data))) == config
    assert from_dict(IrrigationNodeSample, json.loads(json.dumps(to_dict(IrrigationNodeSample())))) == \
        IrrigationNodeSample()


def test_from_dict_defaults_aliases_and_errors() -> None:
    assert from_dict(SeasonSample, {}) == SeasonSample()
    partial = from_dict(SeasonSample, {"climate": {"heater": {"max_minutes": 3}}})
    # missing keys of a group take the defaults of the group's factory, not of the nested class
    assert partial.climate.heater == HeaterSample(max_minutes=3, max_readings=1500)
    assert from_dict(VentSample, {"opening": 50}) == VentSample(open_percent=50)  # the key alias, on read
    assert to_dict(VentSample(open_percent=50)) == {"open_percent": 50, "max_wind_kmh": 40}
    with pytest.raises(ConfigError, match=r"^climate\.heater\.max_minute: unknown field of HeaterSample \(known: "
                                          r"zones, stages_w, "):
        from_dict(SeasonSample, {"climate": {"heater": {"max_minute": 3}}})
    with pytest.raises(ConfigError, match=r"^climate\.vents\.open_percent: given twice \(also as 'opening'\)$"):
        from_dict(SeasonSample, {"climate": {"vents": {"open_percent": 1, "opening": 2}}})
    with pytest.raises(ConfigError, match=r"^watering: must be an object of WateringSample fields, got \[1\]$"):
        from_dict(SeasonSample, {"watering": [1]})
    with pytest.raises(ConfigError, match=r"^climate\.heater\.control_step: must be >= sensor_step \(6\)"):
        from_dict(SeasonSample, {"climate": {"heater": {"sensor_step": 6}}})
    with pytest.raises(ConfigError, match=r"^schedule\.trays: must be an integer in \[1, 1000000\], got '64'$"):
        from_dict(SeasonSample, {"schedule": {"trays": "64"}})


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
    class Tank:
        litres: int = setting(REQUIRED, "Volume of the water tank", range=(5, None), derived=True)
        pumps: int = setting(4, "Pumps", range=(1, None))

        def __post_init__(self) -> None:
            validate(self)

    assert from_dict(Tank, {"litres": 9}) == Tank(litres=9)
    with pytest.raises(ConfigError, match=r"^litres: missing \(it has no default\)$"):
        from_dict(Tank, {"pumps": 3})
    assert [i.default for i in fields_of(Tank)] == [dataclasses.MISSING, 4]


OLD_FLAT_SEASON = {  # a season dict of the flat layout, with one key that the migration does not know
    "crops": ["tomato", "lettuce"], "bed_count": 5, "sowing_day": 0, "year": 2027, "light_hours": None,
    "dimming_steps": [10, 20, 30, 40], "lamps_per_bed": 2, "vent_open": 60, "vent_max_wind": 40,
    "heater_minutes": 8, "heater_readings": 1500, "heater_boost": 16.0, "dose_ml": 128, "refill_ml": 96,
    "runoff": 0.2, "max_doses": 30, "trays": 64, "ramp_rate": 0.001, "evaporation": 1e-06, "max_days": 60,
    "harvest_window_days": 10, "max_ec": 5.0, "rotate_trays": True, "harvest_crews": 5,
}


def test_a_migration_reads_an_old_flat_dict() -> None:
    old = dict(OLD_FLAT_SEASON)
    del old["sowing_day"]  # not in the config
    config = from_dict(SeasonSample, old, migrations=[FLAT_SEASON])
    assert config.crops == ("tomato", "lettuce") and config.bed_count == 5 and config.year == 2027
    assert config.climate.lamps == LampSample(hours=None, dimming_steps=(10, 20, 30, 40), n_lamps=2)
    assert config.climate.vents.open_percent == 60
    assert config.climate.heater == HeaterSample(max_minutes=8, max_readings=1500)
    assert (config.watering.morning_ml, config.watering.noon_ml, config.watering.evening_ml) == (128, 96, 96)
    assert config.schedule.rotate_trays is True
    assert old == {k: v for k, v in OLD_FLAT_SEASON.items() if k != "sowing_day"}  # input left alone
    # the new layout passes through the same migration unchanged
    assert from_dict(SeasonSample, to_dict(config), migrations=[FLAT_SEASON]) == config
    with pytest.raises(ConfigError, match=r"^sowing_day: unknown field of SeasonSample"):
        from_dict(SeasonSample, OLD_FLAT_SEASON, migrations=[FLAT_SEASON])
    with pytest.raises(ConfigError, match=r"^climate\.heater\.max_minutes: set twice: by 'heater_minutes'"):
        from_dict(SeasonSample, {"heater_minutes": 3, "climate": {"heater": {"max_minutes": 4}}},
                  migrations=[FLAT_SEASON])
    drop = moved({})
    assert from_dict(VentSample, {"open_percent": 3}, migrations=[drop, lambda d: {**d, "max_wind_kmh": 5}]) == \
        VentSample(open_percent=3, max_wind_kmh=5)


def test_replace_path_rebuilds_and_validates_the_nested_configs() -> None:
    base = SeasonSample()
    changed = replace_path(base, {"climate.heater.max_minutes": 3, "watering.morning_ml": 64, "year": 2030})
    assert (changed.climate.heater.max_minutes, changed.watering.morning_ml, changed.year) == (3, 64, 2030)
    assert changed.climate.lamps is base.climate.lamps  # untouched groups are shared
    assert get_path(changed, "climate.heater.max_minutes") == 3
    assert replace_path(base, {}) is base
    assert replace_path(base, {"watering": WateringSample(morning_ml=8)}).watering.morning_ml == 8
    cases: list[tuple[dict[str, Any], str]] = [
        ({"climate.heater.max_minutes": 0}, "climate.heater.max_minutes: must be an integer in [1, 10000], got 0"),
        ({"climate.heater.max_minute": 1}, "climate.heater.max_minute: unknown field of HeaterSample (known: "),
        ({"year.x": 1}, "year: is not a nested config (cannot set 'year.x')"),
        ({"watering": WateringSample(), "watering.runoff": 0.1}, "watering: set both as a whole and by"),
        ({"climate.heater.sensor_step": 6}, "climate.heater.control_step: must be >= sensor_step (6)"),
    ]
    for changes, line in cases:
        with pytest.raises(ConfigError) as info:
            replace_path(base, changes)
        assert str(info.value).startswith(line)


# Command line -------------------------------------------------------------------------------------------


def _options(**kwargs) -> tuple[argparse.ArgumentParser, OptionTable]:  # type: ignore[no-untyped-def]
    parser = argparse.ArgumentParser(prog="plan")
    return parser, add_options(parser, SeasonSample, **kwargs)


def test_options_are_named_from_the_paths_with_help_from_the_settings() -> None:
    parser, table = _options(aliases=SEASON_ALIASES, title="season plan")
    flags = [o.flag for o in table.options]
    assert flags[:4] == ["--crop", "--beds", "--year", "--heater-zones"]
    assert {"--heater-max-minutes", "--readings", "--light-hours", "--lamps-dimming-steps", "--vents", "--dose-ml",
            "--watering-runoff", "--ramp-rate", "--heater-ramp-rate", "--rotate-trays"} <= set(flags)
    assert "--heater-serial" not in flags and "--watering-bed-area-dm2" not in flags  # derived
    assert "--heater-max-readings" not in flags and "--watering-noon-ml" not in flags  # aliased
    assert table.option_of["watering.evening_ml"] == "--dose-ml"
    text = " ".join(parser.format_help().split())
    assert "season plan:" in text
    assert "--heater-max-minutes N Longest heating run in minutes; in [1, 10000]; default 8" in text
    assert "--ramp-rate X Largest soil temperature change per hour; in (0, 10]; default 0.001" in text
    assert "--light-hours N|daylight Hours of lamp light a day; in [2, 24]; or 'daylight'; default 14" in text
    assert "--rotate-trays, --no-rotate-trays" in text
    assert "--heater-sensor-step {1,2,3,6}" in text


def test_build_applies_only_the_given_options_to_the_base() -> None:
    parser, table = _options(aliases=SEASON_ALIASES)
    args = parser.parse_args(["--dose-ml", "100", "--light-hours", "daylight", "--heater-max-minutes", "3",
                              "--crop", "tomato", "basil", "--no-rotate-trays", "--lamps-dimming-steps", "5", "6", "7",
                              "--ramp-rate", "1e-4"])
    config = table.build(SeasonSample, args)
    assert config.watering == WateringSample(morning_ml=100, noon_ml=100, evening_ml=100)
    assert config.climate.lamps == LampSample(hours=None, dimming_steps=(5, 6, 7))
    assert (config.climate.heater.max_minutes, config.climate.heater.max_readings) == (3, 1500)
    assert config.crops == ("tomato", "basil") and config.schedule.rotate_trays is False
    assert config.schedule.ramp_rate == 1e-4 and config.climate.heater.ramp_rate == 1e-3
    base = replace_path(SeasonSample(), {"year": 2030, "climate.heater.max_minutes": 5})
    assert table.build(SeasonSample, parser.parse_args([]), base) == base
    assert table.build(SeasonSample, parser.parse_args(["--year", "2031"]), base).climate.heater.max_minutes == 5
    with pytest.raises(TypeError, match="made for SeasonSample"):
        table.build(HeaterSample, args)  # type: ignore[arg-type]


@pytest.mark.parametrize(("argv", "line"), [
    (["--heater-max-minutes", "0"], "error: --heater-max-minutes: must be an integer in [1, 10000], got 0"),
    (["--readings", "0"], "error: --readings: must be an integer in [1, 10000000], got 0"),
    (["--dose-ml", "0"], "error: --dose-ml: must be an integer in [1, 20000], got 0"),
    (["--crop"], f"error: --crop: must name at least one of {list(CROPS)}"),
    (["--crop", "tomato", "cactus"], "error: --crop[1]: must be one of 'tomato', 'pepper', 'lettuce', 'basil', "
                                     "got 'cactus'"),
    (["--heater-sensor-step", "6"], "error: --heater-control-step: must be >= sensor_step (6) and divide 60 and 90, "
                                    "got 3"),
    (["--watering-runoff", "1"], "error: --watering-runoff: must be a number in [0, 1), got 1.0"),
    (["--lamps-dimming-steps", "3", "2", "1"], "error: --lamps-dimming-steps: must be >= 3 strictly increasing "
                                               "integers, got [3, 2, 1]"),
])
def test_a_bad_value_is_one_line_under_its_option(argv: list[str], line: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    parser, table = _options(aliases=SEASON_ALIASES)
    args = parser.parse_args(argv)
    with pytest.raises(SystemExit) as exit_info:
        table.build(SeasonSample, args)
    assert exit_info.value.code == 2
    assert capsys.readouterr().err == line + "\n"


def test_a_value_that_does_not_parse_is_an_argparse_error(capsys: pytest.CaptureFixture[str]) -> None:
    from robocap_msgs_py.cli import OneLineParser

    parser = OneLineParser(prog="plan")
    add_options(parser, SeasonSample, aliases=SEASON_ALIASES)
    with pytest.raises(SystemExit):
        parser.parse_args(["--light-hours", "many"])
    assert capsys.readouterr().err == ("error: --light-hours: must be an integer in [2, 24], or None ('daylight'), "
                                       "got 'many'; run with --help for usage\n")


def test_argv_is_the_inverse_of_build() -> None:
    parser, table = _options(aliases=SEASON_ALIASES)
    config = replace_path(SeasonSample(), {
        "crops": ("lettuce",), "year": 2031, "climate.lamps.hours": None, "climate.heater.stages_w": (400, 800),
        "climate.heater.boost": 0.1 + 0.2, "watering.morning_ml": 64, "watering.noon_ml": 64,
        "watering.evening_ml": 64, "schedule.rotate_trays": False, "schedule.evaporation": 1e-7})
    for changed_only in (False, True):
        argv = table.argv(config, changed_only=changed_only)
        assert table.build(SeasonSample, parser.parse_args(argv)) == config
    assert table.argv(config, changed_only=True) == [
        "--crop", "lettuce", "--year=2031", "--heater-stages-w", "400", "800", "--heater-boost=0.30000000000000004",
        "--light-hours=daylight", "--dose-ml=64", "--evaporation=1e-07", "--no-rotate-trays"]
    assert table.argv(SeasonSample(), changed_only=True) == []
    assert "--rotate-trays" in table.argv(SeasonSample())
    mixed = replace_path(config, {"watering.noon_ml": 32})
    with pytest.raises(ConfigError, match=r"^watering\.noon_ml: is 32 but watering\.morning_ml is 64: "
                                          r"--dose-ml sets both"):
        table.argv(mixed)


def test_an_error_in_a_field_without_an_option_keeps_its_path(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    table = add_options(parser, SeasonSample, only=["climate.heater.sensor_step"])
    with pytest.raises(SystemExit):
        table.build(SeasonSample, parser.parse_args(["--heater-sensor-step", "6"]))
    assert capsys.readouterr().err.startswith("error: climate.heater.control_step: must be >= sensor_step (6)")


def test_only_prefix_and_bad_aliases() -> None:
    parser = argparse.ArgumentParser()
    table = add_options(parser, SeasonSample, only=["year", "climate.heater"], prefix="gh.")
    assert [o.flag for o in table.options][:3] == ["--gh-year", "--gh-heater-zones", "--gh-heater-stages-w"]
    assert all(o.paths[0] == "year" or o.paths[0].startswith("climate.heater.") for o in table.options)
    assert len(table.options) == 9  # year and the heater's fields but its derived serial
    assert table.build(SeasonSample, parser.parse_args(["--gh-heater-max-minutes=2"])).climate.heater.max_minutes == 2
    bad: list[tuple[Any, str]] = [({"--x": ["nope"]}, "'nope' is not a field"),
                                  ({"--x": ["climate.heater.serial"]}, "derived=True"),
                                  ({"--x": ["year", "watering.runoff"]}, "different types"),
                                  ({"x": ["year"]}, "must be an option"),
                                  ({"--x": "year"}, "must be an option")]
    for aliases, match in bad:
        with pytest.raises(TypeError, match=match):
            add_options(argparse.ArgumentParser(), SeasonSample, aliases=aliases)


def test_attached_fields_travel_with_the_config_but_are_no_settings() -> None:
    @dataclass(frozen=True)
    class Run:
        speed: float = setting(1.0, "Speed", range=(0.0, None), open=(True, False))
        log_dir: Any = attached(None, "Where logs go")
        extra: Any = attached(help="Extra parameters per node", factory=dict)

        def __post_init__(self) -> None:
            validate(self)

    run = Run(log_dir="/tmp/x", extra={"pump": {"a": 1}})
    assert [i.path for i in fields_of(Run)] == ["speed"]
    assert to_dict(run) == {"speed": 1.0}
    changed = replace_path(run, {"speed": 2})
    assert (changed.speed, changed.log_dir, changed.extra) == (2.0, "/tmp/x", {"pump": {"a": 1}})
    parser = argparse.ArgumentParser()
    table = add_options(parser, Run)
    assert [o.flag for o in table.options] == ["--speed"]
    assert table.build(Run, parser.parse_args(["--speed", "3"]), run).log_dir == "/tmp/x"
    assert from_dict(Run, {"speed": 4}).extra == {}
    with pytest.raises(TypeError, match="a default or a factory"):
        attached(help="nothing")
    with pytest.raises(TypeError, match="help must say"):
        attached(None)
