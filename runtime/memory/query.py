"""Relational language queries for grounding: "the cup on the table" -> (cup, on-top-of, table).

The runtime has no text encoder, so a query is split at the first known relation phrase into
the target text, the relation and the reference text; each side is then compared with node
labels through the vocabulary's label similarity. A query without a relation phrase is a
plain target. Phrases and their relations are listed in RELATION_PHRASES.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Optional, Tuple

# (phrase, relation, target is the relation's subject). "the cup on the table": the cup is
# on-top-of the table (subject). "the cat under the table": the table is on top of the cat.
RELATION_PHRASES: Tuple[Tuple[str, str, bool], ...] = (
    ("on top of", "on-top-of", True), ("sitting on", "on-top-of", True),
    ("lying on", "on-top-of", True), ("standing on", "on-top-of", True),
    ("on", "on-top-of", True), ("atop", "on-top-of", True), ("upon", "on-top-of", True),
    ("underneath", "on-top-of", False), ("beneath", "on-top-of", False),
    ("under", "on-top-of", False), ("below", "on-top-of", False),
    ("next to", "next-to", True), ("close to", "next-to", True), ("beside", "next-to", True),
    ("near", "next-to", True), ("nearby", "next-to", True), ("by", "next-to", True),
    ("in the", "in-room", True), ("inside", "in-room", True), ("in", "in-room", True),
)

_FILLER = re.compile(r"^(?:please\s+)?(?:(?:find|go to|navigate to|look for|search for|get)"
                     r"\s+)?(?:(?:the|a|an|my|some)\s+)?", re.I)


def _strip(text: str) -> str:
    text = " ".join(text.strip().lower().split())
    text = _FILLER.sub("", text)
    return re.sub(r"^(?:the|a|an|my)\s+", "", text).strip(" .,!?")


@dataclass(frozen=True)
class ParsedQuery:
    text: str
    target: str
    relation: Optional[str] = None
    reference: Optional[str] = None
    target_is_subject: bool = True

    def describe(self) -> str:
        if self.relation is None:
            return "target %r" % self.target
        role = "subject" if self.target_is_subject else "object"
        return "target %r, relation %s (target is its %s), reference %r" % (
            self.target, self.relation, role, self.reference)


def parse_query(text: str) -> ParsedQuery:
    if not isinstance(text, str) or not text.strip():
        raise ValueError("query: got %r, expected a description such as 'the cup on the "
                         "table'" % (text,))
    norm = " ".join(text.strip().lower().split())
    best = None
    for phrase, rel, subj in RELATION_PHRASES:
        m = re.search(r"\b%s\b" % re.escape(phrase), norm)
        if m and m.start() > 0 and (best is None or m.start() < best[0].start()
                                    or (m.start() == best[0].start()
                                        and len(phrase) > len(best[1]))):
            best = (m, phrase, rel, subj)
    if best is not None:
        m, _, rel, subj = best
        target, reference = _strip(norm[:m.start()]), _strip(norm[m.end():])
        if target and reference:
            return ParsedQuery(text, target, rel, reference, subj)
    return ParsedQuery(text, _strip(norm) or norm)
