"""Word vocabulary of the caption decoder: special tokens, word <-> id, JSON-able form.

Built from the training captions only (paper, section 4.1: the test fold's words are unknown to the model).
Ids 0..3 are the special tokens; words follow by decreasing training frequency, ties alphabetically, so the
same captions always give the same ids.
"""

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Final

PAD: Final[str] = "<pad>"
BOS: Final[str] = "<bos>"
EOS: Final[str] = "<eos>"
UNK: Final[str] = "<unk>"
SPECIAL_TOKENS: Final[tuple[str, ...]] = (PAD, BOS, EOS, UNK)
PAD_ID: Final[int] = 0
BOS_ID: Final[int] = 1
EOS_ID: Final[int] = 2
UNK_ID: Final[int] = 3

VOCABULARY_FORMAT: Final[str] = "robocap-word-vocabulary"


class WordVocabulary:
    """Immutable mapping between caption words and decoder ids (0 = <pad>, 1 = <bos>, 2 = <eos>, 3 = <unk>)."""

    __slots__ = ("_index", "_words")

    def __init__(self, words: Sequence[str]) -> None:
        """`words` is the full id -> word table; it must start with the four special tokens."""
        table = tuple(words)
        if table[: len(SPECIAL_TOKENS)] != SPECIAL_TOKENS:
            raise ValueError(f"words: must start with {list(SPECIAL_TOKENS)}, got {list(table[:4])}")
        index: dict[str, int] = {}
        for i, word in enumerate(table):
            if not isinstance(word, str) or not word or word != word.strip() or any(c.isspace() for c in word):
                raise ValueError(f"words[{i}]: {word!r} is not a non-empty token without whitespace")
            if word in index:
                raise ValueError(f"words[{i}]: {word!r} is duplicated (first at {index[word]})")
            index[word] = i
        self._words = table
        self._index = index

    @staticmethod
    def build(captions: Iterable[Sequence[str]], min_count: int = 1) -> "WordVocabulary":
        """Vocabulary of every word seen at least `min_count` times in the (training) captions."""
        if min_count < 1:
            raise ValueError(f"min_count: must be >= 1, got {min_count}")
        counts: Counter[str] = Counter()
        for i, caption in enumerate(captions):
            if isinstance(caption, str):
                raise ValueError(f"captions[{i}]: expected a list of word tokens, got a string")
            for word in caption:
                if word in SPECIAL_TOKENS:
                    raise ValueError(f"captions[{i}]: contains the reserved token {word!r}")
                counts[word] += 1
        kept = sorted((w for w, c in counts.items() if c >= min_count), key=lambda w: (-counts[w], w))
        return WordVocabulary((*SPECIAL_TOKENS, *kept))

    def __len__(self) -> int:
        return len(self._words)

    def __contains__(self, word: object) -> bool:
        return word in self._index

    def __eq__(self, other: object) -> bool:
        return isinstance(other, WordVocabulary) and self._words == other._words

    def __hash__(self) -> int:
        return hash(self._words)

    def __repr__(self) -> str:
        return f"WordVocabulary({len(self)} entries)"

    @property
    def words(self) -> tuple[str, ...]:
        """The id -> word table, specials included."""
        return self._words

    def id_of(self, word: str) -> int:
        """Id of `word`, <unk> if it is not in the vocabulary."""
        return self._index.get(word, UNK_ID)

    def word_of(self, token_id: int) -> str:
        """Word of an id; raises IndexError for ids outside the table."""
        if not 0 <= token_id < len(self._words):
            raise IndexError(f"token id {token_id} outside 0..{len(self._words) - 1}")
        return self._words[token_id]

    def encode(self, words: Sequence[str]) -> list[int]:
        """Ids of the words (no <bos>/<eos> added; unknown words become <unk>)."""
        if isinstance(words, str):
            raise ValueError("words: expected a list of word tokens, got a string")
        return [self._index.get(w, UNK_ID) for w in words]

    def decode(self, ids: Iterable[int]) -> list[str]:
        """Words of the ids up to the first <eos>; <pad> and <bos> are skipped, <unk> is kept."""
        out: list[str] = []
        for token_id in ids:
            t = int(token_id)
            if t == EOS_ID:
                break
            if t in (PAD_ID, BOS_ID):
                continue
            out.append(self.word_of(t))
        return out

    def to_dict(self) -> dict[str, object]:
        """JSON-able form (see `from_dict`)."""
        return {"format": VOCABULARY_FORMAT, "words": list(self._words)}

    @staticmethod
    def from_dict(data: Mapping[str, object]) -> "WordVocabulary":
        """Inverse of `to_dict`; ValueError names the bad field."""
        if not isinstance(data, Mapping):
            raise ValueError(f"expected an object, got {type(data).__name__}")
        if data.get("format") != VOCABULARY_FORMAT:
            raise ValueError(f"format: expected {VOCABULARY_FORMAT!r}, got {data.get('format')!r}")
        words = data.get("words")
        if not isinstance(words, list) or not all(isinstance(w, str) for w in words):
            raise ValueError("words: expected a list of strings")
        return WordVocabulary(words)
