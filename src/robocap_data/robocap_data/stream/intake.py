"""A robot's sensor messages into frames: the checks and conversions in front of the resampler, shared by every path
that forms frames (the live segmenter node, and bag_to_dataset / train --bag reading a bag), so that a bag gives the
frames the live node would have formed from the same messages.

Each method takes the message or its record read from the serialized bytes (robocap_msgs_py.serialized: what the
live node takes, raw, from its subscriptions):

- JointState: the model's joints picked by name (after the joint map) out of any larger or partial message;
- Twist (unstamped): placed by its publication time (live: the DDS source timestamp; in a bag: the log time);
- Odometry: its twist, at its own stamp;
- Image (rgb8/bgr8/mono8/rgba8/bgra8, any size) or CompressedImage (jpeg/png): checked on arrival, converted to the
  layout's size only when a frame uses it.

Every method raises MessageRejected (reason, detail) for a message it cannot use; nothing here logs.
"""

from collections.abc import Iterable, Mapping
from typing import TypeAlias

import numpy as np
import numpy.typing as npt
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CompressedImage, Image, JointState

from robocap_data.stream.frames import AssemblyConfig, Frame
from robocap_data.stream.resample import ResampleConfig, Resampler, parse_joint_map
from robocap_msgs_py.conversions import (
    JointPicker,
    MessageRejected,
    check_compressed_image,
    check_image,
    compressed_image_to_rgb,
    image_to_rgb,
    odometry_to_array,
    stamp_to_ns,
    twist_to_array,
)
from robocap_msgs_py.frame_layout import FrameLayout
from robocap_msgs_py.serialized import (
    CompressedImageRecord,
    ImageRecord,
    JointStateRecord,
    OdometryRecord,
    TwistRecord,
)

Picture: TypeAlias = Image | CompressedImage | ImageRecord | CompressedImageRecord

MAX_ABS_VALUE = 1e6
"""Joint positions (rad, m) and base velocities (m/s, rad/s) beyond this are not physical. (Finite float64 values
beyond float32's range became inf in the frame features and crashed the node: found by fuzzing.)"""


def _check_range(values: Iterable[float], reason: str, what: str) -> None:
    # (plain Python: for the handful of values of one message it is several times faster than numpy's reductions)
    largest = max(map(abs, values), default=0.0)
    if largest > MAX_ABS_VALUE:
        raise MessageRejected(reason, f"{what} {float(largest):.3g} is beyond +-{MAX_ABS_VALUE:g}")


class SensorIntake:
    """Messages in, frames of `layout` out (through a Resampler, `resampler`)."""

    def __init__(self, layout: FrameLayout, config: ResampleConfig | None = None,
                 assembly: AssemblyConfig | None = None) -> None:
        self.layout = layout
        self.config = config or ResampleConfig()
        self.rename: Mapping[str, str] = parse_joint_map(self.config.joint_map, model_joints=layout.joint_names)
        self._joints = JointPicker(layout.joint_names, self.rename)
        try:
            self.resampler: Resampler[Picture] = Resampler(
                layout.joint_names, self._decode, layout.period_s, self.config, assembly or AssemblyConfig())
        except ValueError as exc:
            raise ValueError(f"snap_s: {exc}") from None

    def _decode(self, msg: Picture) -> npt.NDArray[np.uint8]:
        if isinstance(msg, CompressedImage | CompressedImageRecord):
            return compressed_image_to_rgb(msg, self.layout.image_height, self.layout.image_width)
        return image_to_rgb(msg, self.layout.image_height, self.layout.image_width)

    def joint_state(self, msg: JointState | JointStateRecord, source_ns: int | None = None) -> list[Frame]:
        """A JointState (any joints, any order; `source_ns`: when it was published)."""
        positions = self._joints.positions(msg)
        _check_range(positions.values(), "joint_out_of_range", "joint position")
        return self.resampler.add_joints(stamp_to_ns(msg.header.stamp), positions, source_ns=source_ns)

    def twist(self, msg: Twist | TwistRecord, source_ns: int | None = None) -> list[Frame]:
        """A Twist: no stamp, so it goes with the joint state published last before it (`source_ns`), since a
        subscriber may be handed it after the next joint state."""
        twist = twist_to_array(msg)
        _check_range(twist.tolist(), "twist_out_of_range", "base velocity")
        return self.resampler.add_twist(twist, source_ns=source_ns)

    def odometry(self, msg: Odometry | OdometryRecord) -> list[Frame]:
        """An Odometry: its twist at its stamp."""
        twist = odometry_to_array(msg)
        _check_range(twist.tolist(), "twist_out_of_range", "base velocity")
        return self.resampler.add_twist(twist, stamp_to_ns(msg.header.stamp))

    def image(self, msg: Image | ImageRecord) -> list[Frame]:
        """A raw Image (checked now, converted and resized only when a frame uses it)."""
        check_image(msg)
        return self.resampler.add_image(stamp_to_ns(msg.header.stamp), msg)

    def compressed_image(self, msg: CompressedImage | CompressedImageRecord) -> list[Frame]:
        """A jpeg/png CompressedImage (checked now, decoded only when a frame uses it)."""
        check_compressed_image(msg)
        return self.resampler.add_image(stamp_to_ns(msg.header.stamp), msg)

    def flush(self) -> list[Frame]:
        """End of stream: the frames still undecided, with what there is."""
        return self.resampler.flush()
