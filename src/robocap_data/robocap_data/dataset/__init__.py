"""The robocap dataset on disk: episodes (observations, ground truth, captions) with a validating loader.

Public API: the names below. Modules: format (names, records, validation), writer, loader, captions_csv, video.
"""

from robocap_data.dataset.captions_csv import CaptionCsvError, import_captions
from robocap_data.dataset.format import (
    CAPTION_SOURCES,
    FORMAT_NAME,
    FORMAT_VERSION,
    MANIFEST_FILE,
    VIDEO_FPS,
    Dataset,
    DatasetEpisode,
    DatasetError,
    DatasetManifest,
    ManifestEpisode,
    array_specs,
    episode_id,
    episodes_sha256,
    library_versions,
)
from robocap_data.dataset.loader import load_dataset, load_episode, load_manifest
from robocap_data.dataset.video import write_video
from robocap_data.dataset.writer import (
    DatasetWriter,
    EpisodeToWrite,
    encode_npz,
    prepare_output_dir,
    write_dataset,
)

__all__ = [
    "CAPTION_SOURCES", "FORMAT_NAME", "FORMAT_VERSION", "MANIFEST_FILE", "VIDEO_FPS", "CaptionCsvError", "Dataset",
    "DatasetEpisode", "DatasetError", "DatasetManifest", "DatasetWriter", "EpisodeToWrite", "ManifestEpisode",
    "array_specs", "encode_npz", "episode_id", "episodes_sha256", "import_captions", "library_versions",
    "load_dataset", "load_episode", "load_manifest", "prepare_output_dir", "write_dataset", "write_video",
]
