"""The simulator node's still start: exactly idle(start_still_s) while the parameter stays, re-planned at the next
tick when it is changed live (the node's _start_still on a real simulator, without ROS)."""

import dataclasses
from itertools import islice
from types import SimpleNamespace

import pytest

from robocap_sim.node import SimNode, SimNodeConfig
from robocap_sim.simulator import HomeSimulator


def _times(start_still_s: float, change_after: int | None = None, new_value: float = 0.0) -> list[float]:
    with HomeSimulator(SimNodeConfig().sim, seed=3) as sim:
        node = SimpleNamespace(_sim=sim, config=SimNodeConfig(start_still_s=start_still_s))
        start = sim.sim_time
        still = SimNode._start_still(node)  # type: ignore[arg-type]
        times = [obs.t - start for obs in islice(still, change_after)]
        if change_after is not None:
            node.config = dataclasses.replace(node.config, start_still_s=new_value)
            times += [obs.t - start for obs in still]
        return times


def test_unchanged_it_is_one_idle_of_start_still_s() -> None:
    with HomeSimulator(SimNodeConfig().sim, seed=3) as sim:
        start = sim.sim_time
        expected = [obs.t - start for obs in sim.idle(4.0)]
    assert _times(4.0) == pytest.approx(expected)
    assert len(expected) == 13


def test_shortened_live_the_first_action_starts_at_the_next_tick() -> None:
    assert len(_times(600.0, change_after=3, new_value=0.0)) == 3
    assert len(_times(600.0, change_after=3, new_value=1.5)) == 5  # 1.5 s = 5 periods, not yet reached


def test_lengthened_live_the_robot_holds_still_longer() -> None:
    times = _times(1.5, change_after=2, new_value=6.0)
    assert len(times) == 20 and times[-1] == pytest.approx(6.0)
