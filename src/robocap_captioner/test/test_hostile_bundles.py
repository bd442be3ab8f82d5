"""The bundles a red-team pass built against the shipped one (cases 3-7 of issue 12), loaded exactly as they broke:
each is one line and exit 2 from `check_bundle`, with no traceback, and its peak memory stays within 100 MB of
checking the pristine bundle (they used to allocate gigabytes before an error, or grow until killed)."""

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from safetensors.numpy import load_file, save_file

from robocap_captioner.model_bundle import FRAME_ENCODER_FILE, SEQ2SEQ_FILE, BundleError, load_bundle
from robocap_data.bundle import MANIFEST_FILE, default_bundle_path
from robocap_msgs_py.files import sha256_file

RSS_MARGIN_KB = 100 * 1024


def _check(path: Path) -> tuple[int, str, int]:
    """(exit code, stderr, peak RSS in KiB) of `check_bundle` on `path`. A fresh interpreter runs it and reports
    RUSAGE_CHILDREN, whose ru_maxrss is the peak of its only child."""
    code = ("import json, resource, subprocess, sys\n"
            "p = subprocess.run([sys.executable, '-m', 'robocap_captioner.model_bundle', 'check', sys.argv[1]],"
            " stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=300)\n"
            "print(json.dumps([p.returncode, p.stderr, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss]))\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, env=env,
                          timeout=600)
    assert done.returncode == 0, f"check_bundle {path} did not end: {done.stderr[-2000:]}"
    rc, err, rss = json.loads(done.stdout.strip().splitlines()[-1])
    return int(rc), str(err), int(rss)


def _rehash(path: Path, name: str) -> None:
    manifest = json.loads((path / MANIFEST_FILE).read_text())
    manifest["files"][name] = {"sha256": sha256_file(path / name), "size": (path / name).stat().st_size}
    (path / MANIFEST_FILE).write_text(json.dumps(manifest))


def _edit(path: Path, change: Callable[[dict], None]) -> None:
    manifest = json.loads((path / MANIFEST_FILE).read_text())
    change(manifest)
    (path / MANIFEST_FILE).write_text(json.dumps(manifest))


def _nan_in_cae(path: Path) -> None:
    tensors = load_file(str(path / FRAME_ENCODER_FILE))
    name = next(k for k, v in sorted(tensors.items()) if k.startswith("cae") and v.dtype.kind == "f")
    tensors[name].reshape(-1)[0] = float("nan")
    save_file(tensors, str(path / FRAME_ENCODER_FILE), metadata={"format": "robocap-frame-encoder"})
    _rehash(path, FRAME_ENCODER_FILE)


def _set(*keys: str, value: object) -> Callable[[Path], None]:
    def apply(path: Path) -> None:
        def change(manifest: dict) -> None:
            node = manifest
            for key in keys[:-1]:
                node = node[key]
            node[keys[-1]] = value
        _edit(path, change)
    return apply


def _text(text: str) -> Callable[[Path], None]:
    def apply(path: Path) -> None:
        (path / MANIFEST_FILE).write_text(text)
    return apply


def _link_out(path: Path) -> None:
    outside = path.parent / "outside.bin"
    shutil.copy(path / SEQ2SEQ_FILE, outside)  # identical bytes: only the link itself is wrong
    (path / SEQ2SEQ_FILE).unlink()
    (path / SEQ2SEQ_FILE).symlink_to(outside)


def _link_sparse(path: Path) -> None:
    sparse = path.parent / "sparse.bin"
    with open(sparse, "wb") as f:
        f.truncate(3 * 1024**3)
    (path / SEQ2SEQ_FILE).unlink()
    (path / SEQ2SEQ_FILE).symlink_to(sparse)


def _link_other_bundle(path: Path) -> None:
    other = path.parent / "other"
    shutil.copytree(path, other)
    (path / FRAME_ENCODER_FILE).unlink()
    (path / FRAME_ENCODER_FILE).symlink_to(other / FRAME_ENCODER_FILE)


def _sparse_file(path: Path) -> None:  # the same size claim without a link: refused before it is read
    with open(path / SEQ2SEQ_FILE, "wb") as f:
        f.truncate(3 * 1024**3)
    _edit(path, lambda m: m["files"][SEQ2SEQ_FILE].update(size=3 * 1024**3))


CASES: dict[str, tuple[Callable[[Path], None], str]] = {
    "3_nan_cae_weight": (_nan_in_cae, "NaN or infinite"),
    "4_bpe_vocab_400_digits": (_set("frame_encoder_config", "bpe", "base_vocab_size", value=10**400), "out of range"),
    "4_bpe_vocab_2_pow_62": (_set("frame_encoder_config", "bpe", "base_vocab_size", value=2**62), "base_vocab"),
    "5_hidden_size_100000": (_set("model_config", "hidden_size", value=100_000), "parameters"),
    "5_hidden_size_12000": (_set("model_config", "hidden_size", value=12_000), "parameters"),
    "6_manifest_deep_list": (_text("[" * 100_000), MANIFEST_FILE),
    "6_manifest_5000_digit_int": (_text('{"format_version": ' + "9" * 5000 + "}"), MANIFEST_FILE),
    "7_symlink_out_of_bundle": (_link_out, "link"),
    "7_symlink_to_sparse_3GiB": (_link_sparse, "link"),
    "7_symlink_to_other_bundle": (_link_other_bundle, "link"),
    "7_sparse_3GiB_file": (_sparse_file, "byte count"),
}


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    """A copy of the shipped bundle and the peak RSS (KiB) of checking it."""
    path = tmp_path_factory.mktemp("hostile") / "pristine"
    shutil.copytree(default_bundle_path(), path)
    code, err, rss = _check(path)
    assert code == 0, err
    return path, rss


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_hostile_bundle_is_one_line_and_exit_2_within_bounded_memory(case: str, pristine: tuple[Path, int],
                                                                          tmp_path: Path) -> None:
    source, pristine_rss = pristine
    path = tmp_path / "bundle"
    shutil.copytree(source, path)
    damage, words = CASES[case]
    damage(path)
    with pytest.raises(BundleError) as info:
        load_bundle(path)
    assert words in str(info.value), info.value
    code, err, rss = _check(path)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err and err.startswith("error: "), err
    assert len(err) < 400, err
    assert rss <= pristine_rss + RSS_MARGIN_KB, f"peak RSS {rss} KiB vs {pristine_rss} KiB for the pristine bundle"
