"""Where the shipped default model bundle is: installed by robocap_captioner, found through the ament index.

Installed (colcon): ``<share>/robocap_captioner/models/default/``. From a source checkout without colcon:
``src/robocap_captioner/models/default``. The segmenter looks it up by path only, so it does not depend on the
captioner package.
"""

from pathlib import Path
from typing import Final

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

DEFAULT_BUNDLE_RELATIVE: Final[Path] = Path("models") / "default"
SOURCE_BUNDLE: Final[Path] = Path(__file__).resolve().parents[2] / "robocap_captioner" / DEFAULT_BUNDLE_RELATIVE


def default_bundle_path() -> Path:
    """The installed share directory's bundle when it holds one, else the source tree's (which may not exist;
    loading it then says so)."""
    try:
        installed = Path(get_package_share_directory("robocap_captioner")) / DEFAULT_BUNDLE_RELATIVE
    except (PackageNotFoundError, ValueError, LookupError, OSError):
        return SOURCE_BUNDLE
    return installed if (installed / "manifest.json").is_file() else SOURCE_BUNDLE
