"""Human captions from a CSV (`episode,caption`, one caption per row), imported into a dataset."""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Sequence
from pathlib import Path


class CaptionCsvError(ValueError):
    """A row of a captions CSV is wrong. ``str()`` is ``'FILE: row N: problem; fix'``."""

    def __init__(self, file: str | os.PathLike[str], row: int | None, problem: str, fix: str) -> None:
        self.file = str(file)
        self.row = row
        where = f"row {row}: " if row is not None else ""
        super().__init__(f"{self.file}: {where}{problem}; {fix}")


def import_captions(csv_path: str | os.PathLike[str], episode_ids: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """Read human captions from a CSV with header ``episode,caption`` (one caption per row).

    ``episode`` is an id (``ep_0003``) or an index (``3``) among ``episode_ids``. Returns, for each episode
    that has rows, its captions in file order. Rows are numbered from 1 = the header. Raises
    :class:`CaptionCsvError` naming the row of the first bad one (unknown episode, empty caption, wrong number
    of fields) or a missing/unreadable file or header.
    """
    path = Path(csv_path)
    fix_format = "see DATASET.md, 'Human captions'"
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except FileNotFoundError as e:
        raise CaptionCsvError(path, None, "file not found", "pass an existing CSV file") from e
    except IsADirectoryError as e:
        raise CaptionCsvError(path, None, "is a directory", "pass a CSV file") from e
    except OSError as e:
        raise CaptionCsvError(path, None, f"cannot be read: {e.strerror}", "check the file's permissions") from e
    except UnicodeDecodeError as e:
        raise CaptionCsvError(path, None, f"not UTF-8 text ({e.reason} at byte {e.start})",
                              "save the CSV as UTF-8") from e
    known = {eid: eid for eid in episode_ids}
    for i, eid in enumerate(episode_ids):
        known[str(i)] = eid
    out: dict[str, list[str]] = {}
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    row_no = 0
    try:
        for row_no, row in enumerate(reader, start=1):
            if row_no == 1:
                if [c.strip().lower() for c in row] != ["episode", "caption"]:
                    raise CaptionCsvError(path, 1, f"header is {row}, expected ['episode', 'caption']",
                                          fix_format)
                continue
            if not row or all(not c.strip() for c in row):
                continue  # blank line
            if len(row) != 2:
                raise CaptionCsvError(path, row_no, f"{len(row)} fields, expected 2 (episode, caption)",
                                      "quote captions that contain commas")
            ep, caption = row[0].strip(), row[1].strip()
            if ep not in known:
                raise CaptionCsvError(path, row_no, f"unknown episode {ep!r}",
                                      f"use an id ep_0000..{episode_ids[-1] if episode_ids else 'none'} "
                                      "or its index")
            if not caption:
                raise CaptionCsvError(path, row_no, f"empty caption for {ep}", "write a caption or drop the row")
            out.setdefault(known[ep], []).append(" ".join(caption.split()))
    except csv.Error as e:
        raise CaptionCsvError(path, row_no + 1, f"malformed CSV: {e}", fix_format) from e
    if row_no == 0:
        raise CaptionCsvError(path, None, "is empty", "write the header 'episode,caption' and one row per caption")
    return {k: tuple(v) for k, v in out.items()}
