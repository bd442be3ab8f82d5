"""Faults: a node killed mid-action and restarted, late joiners, a paused simulator, broken model bundles.

The graph must recover by itself: the next complete action is captioned from its own frames only, the action in
flight is either captioned or reported lost on /diagnostics, never glued to another action, and nothing hangs.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from robocap_captioner.live_graph import ActionOutcome, GraphConfig, GraphRecord, LiveGraph
from robocap_data.bundle import default_bundle_path
from robocap_msgs_py import topics
from robocap_msgs_py.qos import EVENT_QOS
from robocap_msgs_py.ros2_run import find_executable, loopback_environment, ros_args
from robocap_testing import python_env
from robocap_testing.captioner import TINY_OPTIONS, FakeFrameEncoder
from robocap_testing.episodes import write_synthetic_dataset
from robocap_testing.plugin import node_logs

pytestmark = pytest.mark.ros

MODEL = os.environ.get("ROBOCAP_TEST_MODEL", "")
PERIOD_NS = 300_000_000
# Short timeouts so that a lost action is reported within the test.
FAULT_PARAMETERS = {"segmenter": {"caption_timeout_s": 6.0, "stall_timeout_s": 1.5}}


def _span_ok(outcome: ActionOutcome) -> bool:
    """The caption was made from frames of this action only (one period of slack at either end)."""
    assert outcome.caption is not None
    truth, detail = outcome.truth, outcome.caption
    return (int(detail.start_stamp_ns) >= int(truth.start_stamp_ns) - PERIOD_NS  # type: ignore[call-overload]
            and int(detail.end_stamp_ns) <= int(truth.end_stamp_ns) + PERIOD_NS)  # type: ignore[call-overload]


def _lost_reported(record: GraphRecord) -> int:
    seg = record.diagnostics.get("robocap_segmenter", {})
    lost = sum(int(v) for k, v in seg.items() if k.startswith("lost_actions/"))
    return lost + int(seg.get("uncaptioned_actions", "0"))


def _check_no_glued_captions(record: GraphRecord, logs: str) -> None:
    assert record.unmatched_captions == [], (record.unmatched_captions, logs)
    for outcome in record.outcomes:
        if outcome.caption is not None:
            assert _span_ok(outcome), (outcome.truth, outcome.caption, logs)


def _text(msg: object) -> str:
    assert isinstance(msg, String)
    return str(msg.data)


def _summary(record: GraphRecord) -> str:
    return " | ".join(
        f"{o.truth.index}:{o.truth.kind}:{o.grade or 'lost'}" for o in record.outcomes
    ) + f" | diag {record.diagnostics.get('robocap_segmenter', {})}"


# Every wait below is for an event, with a deadline far beyond what a slow machine needs (a node starts in 3 s on a
# normal day and 10 s on a slow one; an action takes 3-5 s of wall time at x5): a deadline only turns a hang into a
# failure that says what it waited for.
EVENT_TIMEOUT_S = 300.0


def _captions_after_restart(graph: LiveGraph, ready_s: float) -> int:
    """Actions that ended after the restarted node was ready (plus 2 s for discovery) and were captioned."""
    return graph.captioned_after(ready_s + 2.0)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
@pytest.mark.parametrize("victim", ["segmenter", "captioner", "sim"])
def test_a_node_killed_mid_action_and_restarted_the_graph_recovers(
    victim: str, sig: int, ros_domain: int, tmp_path: Path
) -> None:
    # The simulator runs until the graph has shown that it recovered (a restart takes 3 s here, 10 s on a slow
    # machine, and the segmenter must then see a whole action from its start), then it is stopped.
    graph = LiveGraph(GraphConfig(actions=0, speed_factor=5.0, seed=5, model=MODEL, domain_id=ros_domain,
                                  log_dir=tmp_path, parameters=FAULT_PARAMETERS, drain_timeout_s=30.0))
    try:
        graph.start_nodes()
        graph.start_sim()
        graph.wait_until(lambda: len(graph.record.outcomes) >= 1, EVENT_TIMEOUT_S, "the first action")
        frames = graph.record.in_action_frames
        graph.wait_until(lambda: graph.record.in_action_frames >= frames + 4, EVENT_TIMEOUT_S,
                         "the second action to be under way")
        exit_code = graph.kill(victim, sig)
        truths_before = len(graph.record.outcomes)
        if victim == "sim":
            # A restarted simulator restarts its clock and its world, and performs two actions.
            graph.start_node(victim, {"seed": 6, "num_actions": 2})
            graph.wait_ready(victim)
            record = graph.wait()
        else:
            graph.start_node(victim)
            graph.wait_ready(victim)
            ready = time.monotonic()
            graph.wait_until(lambda: _captions_after_restart(graph, ready) >= 1, EVENT_TIMEOUT_S,
                             f"a caption of an action that ended after the restarted {victim} was ready")
            record = graph.stop_sim()
        # An action closed but never captioned is reported by the segmenter after caption_timeout_s.
        uncaptioned = [o for o in record.outcomes if o.caption is None]
        graph.wait_until(lambda: _lost_reported(graph.record) >= len(uncaptioned) or victim == "segmenter",
                         EVENT_TIMEOUT_S, f"the segmenter to report {len(uncaptioned)} uncaptioned actions")
    finally:
        codes = graph.stop()
    logs = node_logs(tmp_path)
    print(f"{victim} {signal.Signals(sig).name}: exit {exit_code}; {_summary(record)}")
    assert exit_code == (-signal.SIGKILL if sig == signal.SIGKILL else 0), logs  # SIGTERM: a clean shutdown
    assert all(codes[name] == 0 for name in ("sim", "segmenter", "captioner")), (codes, logs)
    _check_no_glued_captions(record, logs)
    # The graph recovered: the last complete action is captioned.
    assert record.outcomes and record.outcomes[-1].caption is not None, logs
    if victim == "sim":
        # The action in flight never finished: no truth, no caption, and the segmenter says it lost it.
        assert _lost_reported(record) >= 1, logs
        seg = record.diagnostics["robocap_segmenter"]
        assert int(seg["clock_resets"]) + int(seg.get("lost_actions/stream_gap", "0")) >= 1, logs
        assert len(record.outcomes) == truths_before + 2
    elif victim == "captioner":
        # Closed while no captioner listened: reported as not captioned.
        assert len(uncaptioned) <= _lost_reported(record), logs
    else:
        # The new segmenter session saw the rest of the action in flight at most: never a caption of it.
        assert len({o.caption.session for o in record.outcomes if o.caption}) == 2, logs


def test_late_captioner_and_late_caption_subscriber(ros_domain: int, tmp_path: Path) -> None:
    graph = LiveGraph(GraphConfig(actions=0, speed_factor=5.0, seed=8, model=MODEL, domain_id=ros_domain,
                                  log_dir=tmp_path, parameters=FAULT_PARAMETERS, drain_timeout_s=30.0))
    try:
        graph.start_node("segmenter")
        graph.wait_ready("segmenter")
        graph.start_sim()
        graph.wait_until(lambda: len(graph.record.outcomes) >= 1, EVENT_TIMEOUT_S, "the first action")
        graph.start_node("captioner")  # joins after simulator and segmenter
        graph.wait_ready("captioner")
        ready = time.monotonic()
        # Discovery of the new captioner takes a moment: allow 2 s, then two whole actions must be captioned.
        graph.wait_until(lambda: graph.captioned_after(ready + 2.0) >= 2, EVENT_TIMEOUT_S,
                         "two captions of actions that ended after the captioner was ready")
        record = graph.stop_sim()
        # The actions closed before the captioner came are reported after caption_timeout_s.
        uncaptioned = sum(o.caption is None for o in record.outcomes)
        graph.wait_until(
            lambda: int(graph.record.diagnostics["robocap_segmenter"]["uncaptioned_actions"]) >= uncaptioned,
            EVENT_TIMEOUT_S, f"the segmenter to report {uncaptioned} uncaptioned actions")
        # A subscriber to /robot/caption that joins now still gets the captions (transient local) ...
        late: list[str] = []
        graph.node.create_subscription(String, topics.CAPTION, lambda m: late.append(_text(m)), EVENT_QOS)
        # ... but not with a volatile subscription, which gets only new ones.
        volatile: list[str] = []
        graph.node.create_subscription(
            String, topics.CAPTION, lambda m: volatile.append(_text(m)),
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE))
        captions = [str(o.caption.caption) for o in record.outcomes if o.caption]
        graph.wait_until(lambda: len(late) >= len(captions), EVENT_TIMEOUT_S, "the late subscriber's captions")
    finally:
        codes = graph.stop()
    logs = node_logs(tmp_path)
    print(_summary(record))
    assert codes == {"sim": 0, "segmenter": 0, "captioner": 0}, logs
    _check_no_glued_captions(record, logs)
    # Every action that ended after the captioner was ready and discovered is captioned; earlier ones are reported.
    for outcome in record.outcomes:
        if outcome.truth_received_s > ready + 2.0:
            assert outcome.caption is not None, logs
    assert captions and late == captions and volatile == []


def test_paused_simulator_resumes_and_the_stall_is_reported(ros_domain: int, tmp_path: Path) -> None:
    graph = LiveGraph(GraphConfig(actions=2, speed_factor=5.0, seed=9, model=MODEL, domain_id=ros_domain,
                                  log_dir=tmp_path, parameters=FAULT_PARAMETERS, drain_timeout_s=30.0))

    def segmenter(key: str) -> str:
        return graph.record.diagnostics.get("robocap_segmenter", {}).get(key, "")

    try:
        graph.start_nodes()
        graph.start_sim()
        frames = graph.record.in_action_frames
        graph.wait_until(lambda: graph.record.in_action_frames >= frames + 4, EVENT_TIMEOUT_S,
                         "the first action to be under way")
        graph.kill("sim", signal.SIGSTOP)
        graph.wait_until(lambda: segmenter("stream_stalled") == "true", EVENT_TIMEOUT_S,
                         "the segmenter to report the stalled stream")
        graph.kill("sim", signal.SIGCONT)
        # Checked while the simulator still runs: once it exits, the stream stalls again by design.
        graph.wait_until(lambda: segmenter("stream_stalled") == "false", EVENT_TIMEOUT_S,
                         "the segmenter to report the stream resumed")
        resumed = dict(graph.record.diagnostics["robocap_segmenter"])
        record = graph.wait()
    finally:
        codes = graph.stop()
    logs = node_logs(tmp_path)
    print(_summary(record))
    assert codes == {"sim": 0, "segmenter": 0, "captioner": 0}, logs
    assert int(resumed["stream_stalls"]) >= 1, logs
    # Stamps are simulated time: the paused action is whole, and captioned.
    assert len(record.outcomes) == 2 and all(o.caption is not None for o in record.outcomes), logs
    _check_no_glued_captions(record, logs)
    assert _lost_reported(record) == 0, logs


# --- model bundle faults -------------------------------------------------------------------------------------

def _bundle_copy(tmp_path: Path) -> Path:
    target = tmp_path / "bundle"
    shutil.copytree(Path(MODEL) if MODEL else default_bundle_path(), target)
    return target


def _manifest_edit(path: Path, edit: Callable[[dict[str, object]], None]) -> None:
    data = json.loads((path / "manifest.json").read_text())
    edit(data)
    (path / "manifest.json").write_text(json.dumps(data))


def _truncate(path: Path, name: str) -> None:
    data = (path / name).read_bytes()
    (path / name).write_bytes(data[: len(data) // 3])


def _other_variant(data: dict[str, object]) -> None:
    data["variant"] = "vanilla" if data["variant"] != "vanilla" else "explicit"


def _flip_a_byte(path: Path, name: str) -> None:
    data = bytearray((path / name).read_bytes())
    data[len(data) // 2] ^= 0xFF
    (path / name).write_bytes(bytes(data))


FAULTS: dict[str, tuple[Callable[[Path], None], list[str]]] = {
    "missing": (lambda p: shutil.rmtree(p), ["bundle"]),
    "flipped_byte": (lambda p: _flip_a_byte(p, "frame_encoder.safetensors"), ["frame_encoder.safetensors", "sha256"]),
    "missing_file": (lambda p: (p / "frame_encoder.safetensors").unlink(), ["frame_encoder.safetensors"]),
    "truncated": (lambda p: _truncate(p, "frame_encoder.safetensors"), ["frame_encoder.safetensors"]),
    "hash_mismatch": (lambda p: _manifest_edit(
        p, lambda m: m["files"]["frame_encoder.safetensors"].update(sha256="0" * 64)),  # type: ignore[index]
        ["frame_encoder.safetensors", "sha256"]),
    "format_version": (lambda p: _manifest_edit(p, lambda m: m.update(format_version=99)),
                       ["manifest.json", "format_version"]),
    "truncated_manifest": (lambda p: _truncate(p, "manifest.json"), ["manifest.json"]),
}
CAPTIONER_FAULTS = {
    **FAULTS,
    "truncated_seq2seq": (lambda p: _truncate(p, "seq2seq.safetensors"), ["seq2seq.safetensors"]),
    "wrong_variant": (lambda p: _manifest_edit(p, _other_variant), ["manifest.json", "variant"]),
}
CASES = [("robocap_segmenter", f) for f in FAULTS] + [("robocap_captioner", f) for f in CAPTIONER_FAULTS]


@pytest.mark.parametrize(("package", "fault"), CASES)
def test_broken_bundle_one_clear_line_and_exit_2(package: str, fault: str, ros_domain: int, tmp_path: Path) -> None:
    bundle = _bundle_copy(tmp_path)
    damage, names = CAPTIONER_FAULTS[fault]
    damage(bundle)
    result = subprocess.run([str(find_executable(package, "node")), *ros_args({"model": str(bundle)})],
                            env=loopback_environment(ros_domain), capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    for name in names:
        assert name in result.stderr, (name, result.stderr)


# --- training interrupted ------------------------------------------------------------------------------------

_SAVER = """
import sys, torch
from robocap_testing.captioner import fake_frame_encoder, tiny_config, tiny_vocab
from robocap_captioner.model_bundle import save_bundle
from robocap_captioner.seq2seq import CaptionModel
vocab = tiny_vocab()
i = 0
while True:
    torch.manual_seed(i)
    model = CaptionModel(tiny_config("hybrid", vocab)).eval()
    save_bundle(sys.argv[1], model, vocab, fake_frame_encoder(), {"dataset_seed": 1, "fold": 0, "train_seed": i}, {})
    i += 1
    print(i, flush=True)
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_interrupted_saving_never_leaves_a_bundle_that_does_not_load(sig: int, tmp_path: Path) -> None:
    from robocap_captioner.model_bundle import BundleError, load_bundle

    target = tmp_path / "model"
    for attempt in range(6):
        proc = subprocess.Popen([sys.executable, "-c", _SAVER, str(target)], env=python_env(),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        proc.stdout.readline()  # at least one bundle saved
        time.sleep(0.05 * attempt)  # interrupt at different points of a save
        proc.send_signal(sig)
        proc.wait(timeout=30)
        assert "Traceback" not in (proc.stderr.read() if proc.stderr else "") or sig == signal.SIGINT
        # What is at the path is always a complete bundle (the last one saved), never a half-written one.
        try:
            bundle = load_bundle(target, frame_encoder_loader=FakeFrameEncoder.from_bundle)
        except BundleError as exc:  # pragma: no cover - the failure this test exists for
            pytest.fail(f"interrupted save left a broken bundle: {exc}")
        assert bundle.provenance["dataset_seed"] == 1
        leftovers = sorted(p.name for p in tmp_path.iterdir() if p.name != "model")
        # Temporaries of a killed save may stay behind (named as such), but never replace the bundle.
        assert all(name.startswith(".") or "tmp" in name for name in leftovers), leftovers


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_training_interrupted_at_any_point_never_leaves_a_broken_bundle(sig: int, tmp_path: Path) -> None:
    """`ros2 run robocap_captioner train` killed while loading, fitting the segmenter, training or saving: what is
    at --out afterwards is the previous complete bundle or the new complete one, never a half-written one."""
    from robocap_captioner.model_bundle import load_bundle

    dataset = write_synthetic_dataset(tmp_path / "data", per_kind=2, seed=3)
    out = tmp_path / "bundles" / "model"
    scratch = tmp_path / "scratch"  # the trainer's TMPDIR: what it leaves behind is visible here
    scratch.mkdir()
    env = {**os.environ, "TMPDIR": str(scratch)}
    train = [str(find_executable("robocap_captioner", "train")), "--dataset", str(dataset), "--out", str(out),
             "--variant", "hybrid", "--quiet", *TINY_OPTIONS]
    started = time.monotonic()
    subprocess.run([*train, "--seed", "0"], env=env, check=True, capture_output=True, timeout=300)
    full_s = time.monotonic() - started
    seeds = [0]
    for attempt, fraction in enumerate((0.2, 0.5, 0.8, 0.95), start=1):
        proc = subprocess.Popen([*train, "--seed", str(attempt)], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        time.sleep(fraction * full_s)
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=60)
        bundle = load_bundle(out)  # raises BundleError on anything half-written
        seed = bundle.provenance["train_seed"]
        if proc.returncode == 0:  # finished before the signal
            assert seed == attempt
        else:
            # SIGINT: 130 from our handlers; -SIGINT if it came while the interpreter itself was still starting
            # (the venv's rclpy .pth hook re-executes Python first), before any of our code ran.
            expected = (130, -signal.SIGINT) if sig == signal.SIGINT else (-signal.SIGKILL,)
            assert proc.returncode in expected, (proc.returncode, stderr)
            assert seed in (seeds[-1], attempt), (seed, seeds)
        if sig == signal.SIGINT:
            assert "Traceback" not in stderr, stderr
            if proc.returncode == 130:  # one line: nothing done yet, no bundle written, or which one was
                assert len(stderr.strip().splitlines()) == 1 and "interrupted" in stderr, stderr
                assert (f"wrote only {out}" in stderr) == (seed == attempt), (stderr, seed)
            ours = [p.name for p in scratch.iterdir() if p.name.startswith("robocap-")]  # (torch keeps a cache)
            assert not ours, f"an interrupted trainer left its temporary files: {ours}"
        seeds.append(seed)
        leftovers = [p.name for p in out.parent.iterdir() if p != out]
        assert all(name.startswith(".") for name in leftovers), leftovers  # only a killed save's hidden temporary
    print(f"full training {full_s:.1f} s; bundle seeds after each interruption: {seeds}")
