"""Counting rejected messages and reporting them on /diagnostics."""

from collections import Counter

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

MAX_TEXT = 200
"""Longest text in a /diagnostics value or a rejection warning: a hostile message (a JointState with 100k names) must
not make every report and log line megabytes long."""


def cap(text: str, limit: int = MAX_TEXT) -> str:
    """`text`, cut to `limit` characters (with a note of how much was cut)."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text) - limit} more characters)"


class RejectionCounter:
    """Counts accepted and rejected messages per topic and reason."""

    def __init__(self) -> None:
        self.accepted: Counter[str] = Counter()
        self.rejected: Counter[tuple[str, str]] = Counter()
        self.last_error: dict[str, str] = {}

    def accept(self, topic: str) -> None:
        self.accepted[topic] += 1

    def reject(self, topic: str, reason: str, detail: str) -> None:
        self.rejected[(topic, reason)] += 1
        self.last_error[topic] = cap(f"{reason}: {detail}")

    def total_rejected(self) -> int:
        return sum(self.rejected.values())

    def to_status(
        self, name: str, hardware_id: str, extra: dict[str, str] | None = None
    ) -> DiagnosticStatus:
        """One DiagnosticStatus: WARN when anything was rejected, OK otherwise, with every count as a value."""
        status = DiagnosticStatus()
        status.name = name
        status.hardware_id = hardware_id
        total = self.total_rejected()
        status.level = DiagnosticStatus.WARN if total else DiagnosticStatus.OK
        status.message = f"{total} messages rejected" if total else "all messages accepted"
        values = [KeyValue(key=f"accepted/{t}", value=str(n)) for t, n in sorted(self.accepted.items())]
        values += [
            KeyValue(key=f"rejected/{t}/{r}", value=str(n)) for (t, r), n in sorted(self.rejected.items())
        ]
        values += [KeyValue(key=f"last_error/{t}", value=e) for t, e in sorted(self.last_error.items())]
        values += [KeyValue(key=k, value=v) for k, v in sorted((extra or {}).items())]
        status.values = values
        return status


def diagnostic_array(stamp: Time, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    """A DiagnosticArray with the given statuses."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = statuses
    return msg
