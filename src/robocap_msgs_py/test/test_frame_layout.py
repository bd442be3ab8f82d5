"""The frame layout: the input schema every dataset and bundle manifest records."""

import pytest

from robocap_msgs_py.frame_layout import DEFAULT_LAYOUT, FrameLayout


def test_a_layout_round_trips_and_an_older_manifest_without_twist_source_reads_as_twist() -> None:
    layout = FrameLayout(joint_names=("a", "b"), twist_source="odometry", period_s=0.1)
    assert FrameLayout.from_dict(layout.to_dict()) == layout
    older = {k: v for k, v in DEFAULT_LAYOUT.to_dict().items() if k != "twist_source"}
    assert FrameLayout.from_dict(older).twist_source == "twist"


@pytest.mark.parametrize(("data", "field"), [({"twist_source": "cmd_vel"}, "twist_source"),
                                             ({"joint_names": []}, "joint_names"),
                                             ({"period_s": 0.0}, "period_s"),
                                             ({"wheel_radius": 0.1}, "unknown fields")])
def test_bad_layouts_name_the_field(data: dict[str, object], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        FrameLayout.from_dict({**DEFAULT_LAYOUT.to_dict(), **data})
