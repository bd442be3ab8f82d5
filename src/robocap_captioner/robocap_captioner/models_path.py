"""Where the shipped default model bundle lives.

Installed (colcon): ``<share>/robocap_captioner/models/default/`` (setup.py data_files). From a source
checkout without colcon (PYTHONPATH pointing at src/robocap_captioner): ``src/robocap_captioner/models/default``.
"""

from pathlib import Path
from typing import Final

PACKAGE: Final[str] = "robocap_captioner"
DEFAULT_BUNDLE: Final[str] = "default"
SOURCE_MODELS_DIR: Final[Path] = Path(__file__).resolve().parent.parent / "models"
"""models/ of the source tree (the package's parent directory)."""


def default_bundle_path() -> Path:
    """Directory of the default bundle: the installed share directory when the package is installed and
    holds it, else the source tree's models/default (which may not exist; `load_bundle` then says so)."""
    try:
        from ament_index_python.packages import (  # type: ignore[import-not-found,unused-ignore]
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:
        return SOURCE_MODELS_DIR / DEFAULT_BUNDLE
    try:
        installed = Path(get_package_share_directory(PACKAGE)) / "models" / DEFAULT_BUNDLE
    except (PackageNotFoundError, ValueError, LookupError, OSError):
        return SOURCE_MODELS_DIR / DEFAULT_BUNDLE
    if (installed / "manifest.json").is_file():
        return installed
    return SOURCE_MODELS_DIR / DEFAULT_BUNDLE
