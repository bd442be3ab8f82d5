"""Byte-pair encoding (BPE) over K-means cluster-id sequences: the paper's "chunking" (section 3.1).

Interpretation of the paper's "BPE vocabulary size 200": like subword-nmt's ``-s 200`` it is the number of merge
operations, so the token vocabulary is ``base_vocab_size + num_merges`` (150 cluster ids + up to 200 chunks).

Learning (Sennrich et al. 2016, subword-nmt ``learn``): each action's cluster-id sequence plays the role of a word, so
merges never cross sequence boundaries. The count of a pair is the number of adjacent positions holding it, summed over
all sequences (overlaps counted, as subword-nmt's pair statistics do: ``A A A`` counts ``(A, A)`` twice). The most
frequent pair is merged everywhere (left to right, non-overlapping); ties go to the smallest pair ``(left, right)``.
Learning stops after ``num_merges`` merges or when the best count drops below ``min_frequency``.

Applying (subword-nmt ``apply``): repeatedly merge every occurrence (left to right, non-overlapping) of the present
pair with the lowest merge rank, until no learnt pair is present. This equals applying every merge in rank order.

Token ids: cluster ids are ``0 .. base_vocab_size-1``; merge ``i`` creates token ``base_vocab_size + i``.
"""

from __future__ import annotations

import bisect
import heapq
from collections import Counter, defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from itertools import pairwise

from robocap_msgs_py.config import setting, validate
from robocap_segmenter.errors import SegmenterInputError, SegmenterStateError

MAX_VOCAB = 1_000_000
"""Largest token vocabulary (K-means classes + merges) a model may have: a bound checked before anything is
allocated for it (the paper's is 150 + 200)."""
BPE_FORMAT = "robocap-bpe/1"
_INF = 1 << 62


@dataclass(frozen=True)
class BPEConfig:
    """How many chunks to learn. Defaults follow the paper (BPE vocabulary size 200, read as 200 merges)."""

    num_merges: int = setting(200, "Most BPE merge operations (paper: vocabulary size 200; subword-nmt --symbols)",
                              range=(0, 100_000))
    min_frequency: int = setting(2, "Stop when the most frequent pair occurs fewer times than this (subword-nmt "
                                    "--min-frequency)", range=(1, 100_000))

    def __post_init__(self) -> None:
        validate(self)


def _merge_pass(tokens: Sequence[int], left: int, right: int, new: int) -> list[int]:
    """Replace every (left, right) occurrence, scanning left to right without overlap."""
    out: list[int] = []
    i = 0
    n = len(tokens)
    while i < n:
        if i + 1 < n and tokens[i] == left and tokens[i + 1] == right:
            out.append(new)
            i += 2
        else:
            out.append(tokens[i])
            i += 1
    return out


def _check_ids(seq: Iterable[int], upper: int, what: str) -> list[int]:
    out: list[int] = []
    for pos, value in enumerate(seq):
        try:
            v = int(value)
        except (OverflowError, ValueError, TypeError):
            raise SegmenterInputError(f"{what}[{pos}] = {value!r} is not an id in [0, {upper})") from None
        if v != value or not 0 <= v < upper:
            raise SegmenterInputError(f"{what}[{pos}] = {value!r} is not an id in [0, {upper})")
        out.append(v)
    return out


@dataclass(frozen=True)
class BPEModel:
    """Learnt merges; token ``base_vocab_size + i`` is the concatenation of ``merges[i]``."""

    base_vocab_size: int
    merges: tuple[tuple[int, int], ...]
    _ranks: dict[tuple[int, int], int] = field(init=False, repr=False, compare=False)
    _left_ranks: dict[int, list[int]] = field(init=False, repr=False, compare=False)
    _expansions: tuple[tuple[int, ...], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.base_vocab_size, int) or self.base_vocab_size < 1:
            raise SegmenterStateError(f"BPEModel.base_vocab_size must be an int >= 1, got {self.base_vocab_size!r}")
        merges = tuple((int(a), int(b)) for a, b in self.merges)
        object.__setattr__(self, "merges", merges)
        ranks: dict[tuple[int, int], int] = {}
        left_ranks: dict[int, list[int]] = defaultdict(list)
        expansions: list[tuple[int, ...]] = [(i,) for i in range(self.base_vocab_size)]
        for rank, (a, b) in enumerate(merges):
            existing = self.base_vocab_size + rank
            if not (0 <= a < existing and 0 <= b < existing):
                raise SegmenterStateError(
                    f"BPEModel.merges[{rank}] = ({a}, {b}) refers to a token that does not exist yet "
                    f"(ids must be < {existing})")
            if (a, b) in ranks:
                raise SegmenterStateError(f"BPEModel.merges[{rank}] = ({a}, {b}) repeats merges[{ranks[(a, b)]}]")
            ranks[(a, b)] = rank
            left_ranks[a].append(rank)
            expansions.append(expansions[a] + expansions[b])
        object.__setattr__(self, "_ranks", ranks)
        object.__setattr__(self, "_left_ranks", dict(left_ranks))
        object.__setattr__(self, "_expansions", tuple(expansions))

    @property
    def vocab_size(self) -> int:
        """Number of token ids: cluster ids plus one per merge."""
        return self.base_vocab_size + len(self.merges)

    def token_length(self, token: int) -> int:
        """How many cluster ids a token stands for."""
        return len(self._expansions[token])

    def encode(self, seq: Sequence[int]) -> list[int]:
        """Segment one cluster-id sequence into tokens, exactly like subword-nmt's apply step."""
        tokens = _check_ids(seq, self.base_vocab_size, "seq")
        ranks = self._ranks
        base = self.base_vocab_size
        while len(tokens) >= 2:
            best = min((ranks.get(p, _INF) for p in pairwise(tokens)), default=_INF)
            if best == _INF:
                break
            a, b = self.merges[best]
            tokens = _merge_pass(tokens, a, b, base + best)
        return tokens

    def decode(self, tokens: Sequence[int]) -> list[int]:
        """Expand tokens back into cluster ids."""
        out: list[int] = []
        for t in _check_ids(tokens, self.vocab_size, "tokens"):
            out.extend(self._expansions[t])
        return out

    def stable_prefix(self, pending: Sequence[int]) -> list[int]:
        """Tokens at the start of ``encode(pending + future)`` that are the same for every possible ``future``.

        Runs the merge passes in rank order on ``pending`` while tracking which leading tokens are certain. In a
        left-to-right pass of merge ``(a, b)`` the decision at a position depends only on that token, its right
        neighbour and whether it was consumed by the merge to its left; so only the last certain token can be
        affected by the unknown continuation, and only if it equals ``a`` and was not consumed. Such a token is
        dropped from the certain prefix (with everything after it). The prefix that survives all passes is final,
        and since its tokens cover the same ids in every continuation, encoding splits there:
        ``encode(x + y) == encode(x) + encode(y)`` when ``encode(x + y)`` has a token boundary after ``x``.
        """
        tokens = _check_ids(pending, self.base_vocab_size, "pending")
        ranks = self._ranks
        left_ranks = self._left_ranks
        base = self.base_vocab_size
        last_rank = -1
        while tokens:
            best = min((ranks.get(p, _INF) for p in pairwise(tokens)), default=_INF)
            tail_ranks = left_ranks.get(tokens[-1])
            if tail_ranks is not None:
                j = bisect.bisect_right(tail_ranks, last_rank)
                if j < len(tail_ranks) and tail_ranks[j] < best:
                    best = tail_ranks[j]
            if best == _INF:
                break
            a, b = self.merges[best]
            new = base + best
            out: list[int] = []
            i = 0
            n = len(tokens)
            while i < n:
                t = tokens[i]
                if i + 1 < n and t == a and tokens[i + 1] == b:
                    out.append(new)
                    i += 2
                elif i + 1 == n and t == a:
                    i += 1  # may merge with the unknown next token: uncertain from here on
                else:
                    out.append(t)
                    i += 1
            tokens = out
            last_rank = best
        return tokens

    def to_dict(self) -> dict[str, object]:
        """JSON-able description (format tag, base vocabulary size, merges as [left, right] lists)."""
        return {"format": BPE_FORMAT, "base_vocab_size": self.base_vocab_size,
                "merges": [[a, b] for a, b in self.merges]}

    @staticmethod
    def from_dict(data: dict[str, object]) -> BPEModel:
        """Inverse of ``to_dict``; raises SegmenterStateError on a malformed dict."""
        if data.get("format") != BPE_FORMAT:
            raise SegmenterStateError(f"bpe.format: expected {BPE_FORMAT!r}, got {data.get('format')!r}")
        base = data.get("base_vocab_size")
        merges = data.get("merges")
        if not isinstance(base, int) or isinstance(base, bool) or not 1 <= base <= MAX_VOCAB:
            raise SegmenterStateError(f"bpe.base_vocab_size: expected an int in [1, {MAX_VOCAB}], got {base!r:.40}")
        if not isinstance(merges, list):
            raise SegmenterStateError(f"bpe.merges: expected a list of [left, right], got {type(merges).__name__}")
        pairs: list[tuple[int, int]] = []
        for i, m in enumerate(merges):
            if (not isinstance(m, list | tuple) or len(m) != 2
                    or not all(isinstance(v, int) and not isinstance(v, bool) for v in m)):
                raise SegmenterStateError(f"bpe.merges[{i}]: expected [left, right] ints, got {m!r}")
            pairs.append((m[0], m[1]))
        return BPEModel(base_vocab_size=base, merges=tuple(pairs))


def learn_bpe(sequences: Sequence[Sequence[int]], base_vocab_size: int, config: BPEConfig | None = None) -> BPEModel:
    """Learn merges from training sequences of cluster ids (see the module docstring for the exact rules)."""
    config = config or BPEConfig()
    if not isinstance(base_vocab_size, int) or base_vocab_size < 1:
        raise SegmenterInputError(f"base_vocab_size must be an int >= 1, got {base_vocab_size!r}")
    counter: Counter[tuple[int, ...]] = Counter()
    for s, seq in enumerate(sequences):
        counter[tuple(_check_ids(seq, base_vocab_size, f"sequences[{s}]"))] += 1
    words = [list(w) for w in counter]
    freqs = list(counter.values())

    stats: dict[tuple[int, int], int] = defaultdict(int)
    where: dict[tuple[int, int], set[int]] = defaultdict(set)
    for idx, w in enumerate(words):
        for p in pairwise(w):
            stats[p] += freqs[idx]
            where[p].add(idx)
    heap = [(-c, p) for p, c in stats.items()]
    heapq.heapify(heap)

    merges: list[tuple[int, int]] = []
    while len(merges) < config.num_merges:
        while heap and stats.get(heap[0][1], 0) != -heap[0][0]:
            heapq.heappop(heap)  # stale entry
        if not heap or -heap[0][0] < config.min_frequency:
            break
        _, pair = heapq.heappop(heap)
        a, b = pair
        new = base_vocab_size + len(merges)
        merges.append(pair)
        changed: set[tuple[int, int]] = set()
        for idx in sorted(where.pop(pair, ())):
            w = words[idx]
            new_w = _merge_pass(w, a, b, new)
            if len(new_w) == len(w):
                continue  # stale index: the pair is no longer in this word
            f = freqs[idx]
            for p in pairwise(w):
                stats[p] -= f
                changed.add(p)
            for p in pairwise(new_w):
                stats[p] += f
                where[p].add(idx)
                changed.add(p)
            words[idx] = new_w
        for p in changed:
            c = stats[p]
            if c <= 0:
                del stats[p]
            else:
                heapq.heappush(heap, (-c, p))
    return BPEModel(base_vocab_size=base_vocab_size, merges=tuple(merges))


class IncrementalBPEEncoder:
    """Live BPE: feed cluster ids one at a time, get tokens as soon as they can no longer change.

    For every sequence, ``push(x0) + push(x1) + ... + flush()`` equals ``model.encode([x0, x1, ...])``.
    ``flush`` ends the current action (sequence) and resets the encoder for the next one.
    """

    def __init__(self, model: BPEModel) -> None:
        self.model = model
        self._pending: list[int] = []

    @property
    def pending(self) -> tuple[int, ...]:
        """Cluster ids received but not yet covered by emitted tokens."""
        return tuple(self._pending)

    def push(self, cluster_id: int) -> list[int]:
        """Add one cluster id; return the tokens that became final (often none)."""
        self._pending.extend(_check_ids([cluster_id], self.model.base_vocab_size, "cluster_id"))
        final = self.model.stable_prefix(self._pending)
        if final:
            consumed = sum(self.model.token_length(t) for t in final)
            del self._pending[:consumed]
        return final

    def flush(self) -> list[int]:
        """End of the action: return the remaining tokens and reset."""
        out = self.model.encode(self._pending)
        self._pending = []
        return out

    def reset(self) -> None:
        """Drop pending ids without emitting them (e.g. an aborted action)."""
        self._pending = []
