"""Toy configs of a made-up greenhouse, declared with robocap_msgs_py.config, for the library's own tests.

They belong to no robocap component on purpose (the real configs are tested by their owners): two node configs
whose flattened groups give flat ROS names, and a season plan composed of nested configs, with the migration
that reads an older, flat season dict and the option names of an older command line."""

from dataclasses import dataclass
from itertools import pairwise

from robocap_msgs_py.config import ConfigError, fmt, group, moved, setting, validate

CROPS = ("tomato", "pepper", "lettuce", "basil")


# Two nodes of the greenhouse --------------------------------------------------------------------------------


@dataclass(frozen=True)
class MistingSample:
    """Misting in pulses; a cross-field rule between two start-up durations."""

    pulse_s: float = setting(1.0, "Length of one mist pulse", unit="s", range=(0.0, 60.0), open=(True, False))
    min_pulses: int = setting(3, "Pulses in one misting round", range=(2, None))
    pause_s: float = setting(10.0, "Pause between two pulses", unit="s", range=(0.0, None), open=(True, False))

    def __post_init__(self) -> None:
        validate(self)
        if not self.pause_s > self.pulse_s:
            raise ConfigError("pause_s", f"must be larger than pulse_s ({fmt(self.pulse_s)}), got {fmt(self.pause_s)}")


@dataclass(frozen=True)
class FrostGuardSample:
    """Frost protection; most thresholds may change while the node runs."""

    confirm_s: float = setting(2.0, "Frost guard acts once the air stays below freezing this long", unit="s",
                               range=(0.5, 90.0), live=True)
    max_run_s: float = setting(900.0, "The frost heater is stopped after running this long", unit="s",
                               range=(0.0, None), open=(True, False), live=True)
    min_cycles: int = setting(2, "Heater cycles needed before the guard reports success", range=(1, None))
    dew_margin: float = setting(4e-3, "Least humidity gap to the dew point that counts as dry", unit="kg/kg",
                                range=(0.0, None), open=(True, False), live=True)
    gust_tolerance: float = setting(0.25, "Wind below this counts as calm", unit="m/s", range=(0.0, None),
                                    open=(True, False), live=True)
    backoff_factor: float = setting(2.0, "After a sensor fault, confirm_s is stretched by this", range=(1.0, None))
    max_sensor_gap_s: float = setting(30.0, "Readings further apart than this: the sensor is lost", unit="s",
                                      range=(0.0, 600.0), open=(True, False))

    def __post_init__(self) -> None:
        validate(self)
        if self.max_run_s <= self.confirm_s:
            raise ConfigError("max_run_s",
                              f"must exceed confirm_s ({fmt(self.confirm_s)}), got {fmt(self.max_run_s)}")


@dataclass(frozen=True)
class GreenhouseNodeSample:
    """A node config with its own fields and two flattened groups (their fields keep short ROS names)."""

    site: str = setting("", "Name of the greenhouse; empty = the host name")
    night_mode: bool = setting(True, "Dim the grow lights between dusk and dawn")
    report_period_s: float = setting(1.0, "Period of status reports", unit="s", range=(0.05, 60.0))
    alarm_repeat_s: float = setting(5.0, "Least time between two alarms of one sensor", unit="s", range=(0.0, None),
                                    live=True)
    misting: MistingSample = group(MistingSample, "Mist pulses", flatten=True)
    frost: FrostGuardSample = group(FrostGuardSample, "Frost protection", flatten=True)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class IrrigationNodeSample:
    """A node config with every ROS parameter type: ints, floats, strings, bools and their lists."""

    controller_id: int = setting(0, "Bus address of the valve controller on the greenhouse's field bus",
                                 range=(0, 65535))
    flow_rate: float = setting(1.0, "Litres per minute through one open valve", range=(0.1, 50.0), live=True)
    cycles: int = setting(0, "Watering cycles to run, then stop (0 = endless)", range=(0, None))
    bed_shares: tuple[float, float, float, float] = setting(
        (1.0, 1.0, 1.0, 1.0), "Relative water shares of the tomato, pepper, lettuce and basil beds",
        range=(0.0, None), live=True)
    sensor_frame: str = setting("bench_3", "Bench the soil sensors are mounted on")
    valve_names: tuple[str, ...] = setting((), "'BED:=VALVE' valve assignments")
    retry_minutes: tuple[int, ...] = setting((2, 5), "Minutes before re-opening a stuck valve, one per try",
                                             range=(1, 60))
    min_sensors: int = setting(0, "Water only once this many soil sensors report", range=(0, 64))
    control_hz: int = setting(50, "Rate of the valve control loop", range=(1, 1000), ros=False)

    def __post_init__(self) -> None:
        validate(self)
        if not any(share > 0.0 for share in self.bed_shares):
            raise ConfigError("bed_shares", f"at least one share must be > 0, got {fmt(self.bed_shares)}")


# A season plan, composed of nested configs ------------------------------------------------------------------


@dataclass(frozen=True)
class HeaterSample:
    """Nested (not flattened) under a flattened group; a derived field and cross-field rules."""

    zones: int = setting(10, "Heating zones", range=(1, 4096))
    stages_w: tuple[int, ...] = setting((500, 1000, 2000), "Power of each heating stage in watts", range=(1, 5000))
    sensor_step: int = setting(1, "Read every n-th temperature sensor", choices=(1, 2, 3, 6))
    control_step: int = setting(3, "Adjust the power every n-th reading", range=(1, 60))
    boost: float = setting(16.0, "Extra power on cold mornings in percent (0 disables it)", range=(0.0, 100.0))
    max_minutes: int = setting(20, "Longest heating run in minutes", range=(1, 10_000))
    ramp_rate: float = setting(1e-3, "Largest air temperature rise per second", range=(0.0, 1.0),
                               open=(True, False))
    max_readings: int = setting(10_000, "Keep at most this many readings", range=(1, 10_000_000))
    serial: int = setting(0, "Serial number (set by the installer)", range=(0, 2**32 - 1), derived=True)

    def __post_init__(self) -> None:
        validate(self)
        if not 1 <= len(self.stages_w) <= 5:
            raise ConfigError("stages_w", f"must be 1 to 5 stages, got {len(self.stages_w)}")
        if self.control_step < self.sensor_step or 60 % self.control_step or 90 % self.control_step:
            raise ConfigError("control_step", f"must be >= sensor_step ({self.sensor_step}) and divide 60 and 90, "
                                              f"got {self.control_step}")


@dataclass(frozen=True)
class LampSample:
    """`hours = None` means 'follow the daylight'."""

    hours: int | None = setting(14, "Hours of lamp light a day", range=(2, 24), none_means="daylight", ros=False)
    dimming_steps: tuple[int, ...] = setting(tuple(range(10, 101, 10)), "Brightness levels in percent, increasing",
                                             range=(1, None))
    n_lamps: int = setting(4, "Lamps per bed", range=(1, 100))

    def __post_init__(self) -> None:
        validate(self)
        if len(self.dimming_steps) < 3 or any(b <= a for a, b in pairwise(self.dimming_steps)):
            raise ConfigError("dimming_steps",
                              f"must be >= 3 strictly increasing integers, got {list(self.dimming_steps)}")


@dataclass(frozen=True)
class VentSample:
    """`open_percent` was once stored as `opening`."""

    open_percent: int = setting(30, "How far the roof vents open", range=(0, 100), key="opening")
    max_wind_kmh: int = setting(40, "Close the vents above this wind speed", range=(1, 200))

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class ClimateSample:
    """Three nested groups, one of them with the season's own defaults (a factory)."""

    heater: HeaterSample = group(lambda: HeaterSample(max_minutes=8, max_readings=1500), "Heating")
    lamps: LampSample = group(LampSample, "Grow lights")
    vents: VentSample = group(VentSample, "Roof vents")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class WateringSample:
    """A group that is not flattened; three doses that one old option sets together."""

    morning_ml: int = setting(250, "Water per plant in the morning", range=(1, 20_000))
    noon_ml: int = setting(250, "Water per plant at noon", range=(1, 20_000))
    evening_ml: int = setting(250, "Water per plant in the evening", range=(1, 20_000))
    runoff: float = setting(0.2, "Share of the water that may drain away", range=(0.0, 1.0), open=(False, True))
    max_doses: int = setting(30, "Most doses a day", range=(1, 10_000))
    bed_area_dm2: int = setting(22, "Area of a bed in square decimetres", range=(1, 100_000), derived=True)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class ScheduleSample:
    """A flattened group; `ramp_rate` is also a field of HeaterSample (options --ramp-rate, --heater-ramp-rate)."""

    trays: int = setting(64, "Seed trays per sowing", range=(1, 1_000_000))
    ramp_rate: float = setting(1e-3, "Largest soil temperature change per hour", range=(0.0, 10.0),
                               open=(True, False))
    evaporation: float = setting(1e-6, "Share of the water lost per hour", range=(0.0, 1.0))
    max_days: int = setting(60, "Days to grow at most", range=(1, 100_000))
    harvest_window_days: int = setting(10, "Days a ripe crop may wait", range=(1, 100_000))
    max_ec: float = setting(5.0, "Highest nutrient conductivity (0 disables the limit)", range=(0.0, 1e6))
    rotate_trays: bool = setting(True, "Turn the trays half around each day")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class SeasonSample:
    """The composed config: own fields, flattened and nested groups."""

    crops: tuple[str, ...] = setting(CROPS, "Crops to plant", choices=CROPS)
    bed_count: int = setting(12, "Raised beds in use", range=(2, 500))
    year: int = setting(2024, "Year of the season", range=(1900, 2200))
    climate: ClimateSample = group(ClimateSample, "Climate control", flatten=True)
    watering: WateringSample = group(WateringSample, "Watering")
    schedule: ScheduleSample = group(ScheduleSample, "Sowing and harvest", flatten=True)
    harvest_crews: int = setting(5, "Crews at harvest time", range=(1, 1000))

    def __post_init__(self) -> None:
        validate(self)
        if not self.crops:
            raise ConfigError("crops", f"must name at least one of {list(CROPS)}")
        if len(set(self.crops)) < len(self.crops):
            raise ConfigError("crops", f"duplicates in {list(self.crops)}")


FLAT_SEASON = moved({
    "light_hours": "climate.lamps.hours", "dimming_steps": "climate.lamps.dimming_steps",
    "lamps_per_bed": "climate.lamps.n_lamps", "vent_open": "climate.vents.open_percent",
    "vent_max_wind": "climate.vents.max_wind_kmh", "heater_minutes": "climate.heater.max_minutes",
    "heater_readings": "climate.heater.max_readings", "heater_boost": "climate.heater.boost",
    "dose_ml": "watering.morning_ml", "refill_ml": ["watering.noon_ml", "watering.evening_ml"],
    "runoff": "watering.runoff", "max_doses": "watering.max_doses",
    "trays": "schedule.trays", "ramp_rate": "schedule.ramp_rate", "evaporation": "schedule.evaporation",
    "max_days": "schedule.max_days", "harvest_window_days": "schedule.harvest_window_days",
    "max_ec": "schedule.max_ec", "rotate_trays": "schedule.rotate_trays",
})
"""An older, flat season dict -> the nested layout (one old key, `refill_ml`, sets two fields)."""

SEASON_ALIASES = {
    "--light-hours": ["climate.lamps.hours"],
    "--readings": ["climate.heater.max_readings"],
    "--vents": ["climate.vents.open_percent"],
    "--dose-ml": ["watering.morning_ml", "watering.noon_ml", "watering.evening_ml"],
    "--beds": ["bed_count"],
    "--crop": ["crops"],
}
"""Option names of an older command line, kept as aliases."""
