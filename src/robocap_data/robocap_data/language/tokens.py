"""The one tokenizer of robocap: every caption is split into words here (training vocabularies, BLEU, parsing)."""

import re
from typing import Final

_TOKEN_RE: Final = re.compile(r"[a-z0-9]+(?:'[a-z]+)*")


def normalize_caption(text: str) -> list[str]:
    """Lowercase word tokens with punctuation stripped ("Bring me the tea-pot!" -> bring me the tea pot)."""
    return _TOKEN_RE.findall(text.lower().replace("\u2019", "'").replace("`", "'"))
