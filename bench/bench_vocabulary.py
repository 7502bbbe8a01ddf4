"""Vocabulary benchmark: instruction -> label, time and false readings of random letters.

    python bench/bench_vocabulary.py [--repeat N]

Peer, same run, same phrase table: difflib.get_close_matches (cutoff 0.8, the matcher the
vocabulary used before) over every word without an exact match, left to right, stopping
at the first hit. Ours: the vocabulary's exact scan with the bounded edit-distance match.
"""
from __future__ import annotations

import argparse
import difflib
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from timing import median_s  # noqa: E402  (bench/timing.py)
from runtime.perception.vocabulary import (STOPWORDS, Vocabulary,  # noqa: E402
                                           normalise)


def difflib_resolve(vocab: Vocabulary, keys, text: str):
    """The peer: exact phrase lookup, else difflib on each content word, first hit wins."""
    words = normalise(text)
    for i, w in enumerate(words):
        hit = vocab._exact_at(words, i)
        if hit is not None and vocab._phrases[hit[1]] is not None:
            return vocab._phrases[hit[1]]
        if w in STOPWORDS or len(w) < 4:
            continue
        close = difflib.get_close_matches(w, keys, n=1, cutoff=0.8)
        if close and vocab._phrases[close[0]] is not None:
            return vocab._phrases[close[0]]
    return None


def ours(vocab: Vocabulary, text: str):
    try:
        return str(vocab.resolve(text))
    except ValueError:
        return None


def timed(fn, repeat: int) -> float:
    """Median milliseconds per call."""
    return median_s(fn, repeat) * 1e3


def random_words(rng, n_chars: int) -> str:
    letters = np.array(list("abcdefghijklmnopqrstuvwxyz"))
    out = []
    while len(" ".join(out)) < n_chars:
        out.append("".join(rng.choice(letters, rng.integers(5, 10))))
    return " ".join(out)[:n_chars]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    vocab = Vocabulary.load()
    keys = [p for p in vocab._phrases if len(p) >= 4]
    rng = np.random.default_rng(3)
    cases = [
        ("everyday word", "where did I leave my rucksack"),
        ("typo", "please find the telivision"),
        ("unknown object", "find the unicorn"),
        ("480 chars, object last", random_words(rng, 470) + " backpack"),
        ("480 chars, no object", random_words(rng, 480)),
        ("10 kB, object last", random_words(rng, 10000) + " backpack"),
    ]
    print("median ms of one lookup (%d runs); ours refuses text over 500 characters"
          % args.repeat)
    print("  %-24s %-14s %9s %-14s %9s" % ("case", "ours", "ms", "difflib", "ms"))
    for name, text in cases:
        reps = args.repeat if len(text) < 1000 else max(3, args.repeat // 5)
        a, b = ours(vocab, text), difflib_resolve(vocab, keys, text)
        t_ours = timed(lambda: ours(vocab, text), reps)
        t_peer = timed(lambda: difflib_resolve(vocab, keys, text), reps)
        print("  %-24s %-14s %9.3f %-14s %9.3f" % (name, a or "-", t_ours, b or "-", t_peer))
    # False readings: random letter words (4-9 letters, 1-4 words) read as an object by a
    # fuzzy match (an exact hit is a real word that came up by chance and is not counted).
    n, fuzzy_ours, fuzzy_peer = 3000, 0, 0
    rng = np.random.default_rng(7)
    letters = np.array(list("abcdefghijklmnopqrstuvwxyz"))
    for _ in range(n):
        words = ["".join(rng.choice(letters, rng.integers(4, 10)))
                 for _ in range(rng.integers(1, 5))]
        text = " ".join(words)
        objects = [m for m in vocab.mentions(text) if m.label is not None]
        fuzzy_ours += bool(objects and objects[0].fuzzy)
        exact = any(vocab._exact_at(words, i) for i in range(len(words)))
        fuzzy_peer += (not exact) and difflib_resolve(vocab, keys, text) is not None
    print("random letter texts read as an object by a fuzzy match: ours %d of %d, "
          "difflib %d of %d" % (fuzzy_ours, n, fuzzy_peer, n))
    return 0


if __name__ == "__main__":
    sys.exit(main())
