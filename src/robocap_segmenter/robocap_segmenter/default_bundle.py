"""Where the shipped default model bundle is installed (by robocap_captioner), found through the ament index."""

from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

DEFAULT_BUNDLE_RELATIVE = Path("models") / "default"


def default_bundle_path() -> Path:
    """`share/robocap_captioner/models/default` of the installed captioner, else the source tree's copy."""
    try:
        return Path(get_package_share_directory("robocap_captioner")) / DEFAULT_BUNDLE_RELATIVE
    except PackageNotFoundError:
        return Path(__file__).resolve().parents[2] / "robocap_captioner" / DEFAULT_BUNDLE_RELATIVE
