"""Benchmark: CPU time to caption one action, per variant, greedy and beam search.

    python -m robocap_captioner.decode_benchmark [--out decode_benchmark.json] [--repeats 20] [--threads 1]

Paper-sized models (one layer, 160 units, 80-word vocabulary, 350 BPE tokens) with random weights. Inputs:
130 raw frames (vanilla, implicit) or 65 tokens (explicit, hybrid; BPE roughly halves the length). Random
weights never emit <eos>, so every caption runs to `max_length` words: the 30-word rows are the worst case,
the 10-word rows a typical caption. Prints a table and writes JSON (atomically).
"""

import argparse
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from robocap_captioner.seq2seq import VARIANTS, CaptionModel, Seq2SeqConfig, beam_search, greedy_decode
from robocap_captioner.vocabulary import WordVocabulary
from robocap_msgs_py.files import atomic_write_json


def _time_decode(
    model: CaptionModel, x: np.ndarray, vocab: WordVocabulary, beam: int, max_length: int, repeats: int
) -> list[float]:
    """Milliseconds of each of `repeats` decodes (after one warm-up)."""
    times: list[float] = []
    for i in range(repeats + 1):
        start = time.perf_counter()
        if beam == 1:
            greedy_decode(model, x, vocab, max_length=max_length)
        else:
            beam_search(model, x, vocab, beam_size=beam, max_length=max_length)
        if i:
            times.append(1000.0 * (time.perf_counter() - start))
    return times


def run_benchmark(repeats: int = 20, frames: int = 130, seed: int = 0) -> list[dict[str, Any]]:
    """Median milliseconds per caption for each (variant, decoder, max_length)."""
    vocab = WordVocabulary.build([[f"w{i}" for i in range(80)]])
    rng = np.random.default_rng(seed)
    rows: list[dict[str, Any]] = []
    for variant in VARIANTS:
        torch.manual_seed(seed)
        config = Seq2SeqConfig(variant=variant, word_vocab_size=len(vocab), token_vocab_size=350)
        model = CaptionModel(config).eval()
        if config.uses_tokens:
            x: np.ndarray = rng.integers(0, 350, size=frames // 2)
        else:
            x = rng.standard_normal((frames, 22)).astype(np.float32)
        for max_length in (10, 30):
            for decoder, beam in (("greedy", 1), ("beam", 5)):
                times = _time_decode(model, x, vocab, beam, max_length, repeats)
                rows.append(
                    {
                        "variant": variant,
                        "decoder": decoder,
                        "beam_size": beam,
                        "input_len": int(x.shape[0]),
                        "max_length": max_length,
                        "median_ms": statistics.median(times),
                        "max_ms": max(times),
                    }
                )
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m robocap_captioner.decode_benchmark")
    parser.add_argument("--out", default="decode_benchmark.json", help="JSON file to write")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        print("error: --repeats: must be >= 1; pass a positive count", file=sys.stderr)
        return 2
    if args.threads < 1:
        print("error: --threads: must be >= 1; pass a positive count", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    rows = run_benchmark(args.repeats)
    print(f"{'variant':<9} {'decoder':<7} {'in_len':>6} {'max_len':>7} {'median ms':>10} {'max ms':>8}")
    for r in rows:
        print(
            f"{r['variant']:<9} {r['decoder'] + str(r['beam_size']):<7} {r['input_len']:>6} {r['max_length']:>7} "
            f"{r['median_ms']:>10.2f} {r['max_ms']:>8.2f}"
        )
    out = Path(args.out)
    payload = {"threads": args.threads, "torch": torch.__version__, "rows": rows}
    atomic_write_json(out, payload)
    return 0


if __name__ == "__main__":
    sys.exit(main())
