"""QoS profiles shared by publishers and subscribers of the robocap graph."""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

SENSOR_QOS: QoSProfile = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=50,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""Subscribers of sensor streams: best effort (like rclpy's sensor-data profile, so a best-effort camera driver also
matches), with a deeper queue than that profile's 5 so that a busy moment does not drop frames."""


def sensor_qos(depth: int) -> QoSProfile:
    """SENSOR_QOS with a queue of `depth` messages (e.g. high-rate streams taken in batches)."""
    return QoSProfile(history=SENSOR_QOS.history, depth=depth, reliability=SENSOR_QOS.reliability,
                      durability=SENSOR_QOS.durability)


SENSOR_PUBLISHER_QOS: QoSProfile = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""The simulator publishes reliably; reliable publishers match both reliable and best-effort subscribers."""

EVENT_QOS: QoSProfile = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Low-rate events (ground truth, closed actions, captions): reliable, and late joiners get the recent ones."""

ACTION_QOS: QoSProfile = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Closed actions from the segmenter: reliable, not replayed to late joiners (a restarted captioner must not
caption old actions twice)."""

EVENT_LISTENER_QOS: QoSProfile = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Subscriptions to events a node only acts on as they come (the executive's boundary hints, caption details):
volatile, so that a volatile publisher (`ros2 topic pub` with default QoS, a robot executive written the usual way)
matches as well as a transient-local one; a transient-local subscription would refuse the volatile publisher."""
