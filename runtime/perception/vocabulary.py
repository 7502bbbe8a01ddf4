"""The label vocabulary: instructions -> detector labels, and label-to-label similarity.

resolve("where is my rucksack") -> "backpack": the text is normalised (lower case, no
punctuation), then scanned left to right for the longest known phrase (a detector label, a
synonym from SYNONYMS, or the singular of either); a word with no exact match is matched
fuzzily against the same phrases, to absorb typos ("telivision"): a word of 5 to 9
letters within one edit (insertion, deletion, substitution or swap of neighbours), a longer
one within two, and the first letter right, so random letters do not turn into objects. The scan stops at the first object
mentioned, which is the target ("the remote on the couch" -> remote). The result is a
ResolvedLabel: the label as a str, which also says how the text named it (.how "exact",
"synonym" or "fuzzy"; .said, the user's words; .describe() -> "tablet -> dining table
(fuzzy)"), so a caller can tell the user when a guess was made. An instruction that names no
known object raises UnknownObjectError listing the closest labels; one longer than
MAX_TEXT_CHARS raises ValueError before any matching.

Similarity comes from sentence embeddings (all-MiniLM-L6-v2) precomputed by
models/build_label_embeddings.py for every label and room word and shipped in
models/label_embeddings.npz; the runtime only reads that file. A synonym shares its
label's vector (the table says they are the same thing). Limit: there is no text encoder
on the robot, so free text is embedded as the mean of the vectors of the known words it
contains (labels, synonyms, room words); words outside the vocabulary add nothing.
"""
from __future__ import annotations

import difflib
import itertools
import logging
import os
import re
from typing import Dict, Iterable, Iterator, List, Optional, Sequence, Tuple

import numpy as np

from runtime.labels import LabelFileError, coco_names, read_label_file
from runtime.paths import MODELS_DIR, resolve as resolve_path

log = logging.getLogger(__name__)

DEFAULT_EMBEDDINGS_PATH = os.path.join(MODELS_DIR, "label_embeddings.npz")

# Everyday words for the COCO classes. "bag" means the backpack (the GRIP-R target; a
# handbag is "purse"/"handbag"); "table"/"desk" are COCO's dining table; "glass" is the wine
# glass and "mug" the cup; "computer" is the laptop, "screen"/"monitor" the tv.
SYNONYMS: Dict[str, str] = {
    # person and animals
    "human": "person", "man": "person", "woman": "person", "people": "person",
    "someone": "person", "somebody": "person", "child": "person", "kid": "person",
    "boy": "person", "girl": "person", "pedestrian": "person",
    "puppy": "dog", "doggy": "dog", "kitten": "cat", "kitty": "cat", "pony": "horse",
    "lamb": "sheep", "calf": "cow", "teddy": "teddy bear", "stuffed animal": "teddy bear",
    "soft toy": "teddy bear", "plush toy": "teddy bear", "cuddly toy": "teddy bear",
    # vehicles and street
    "bike": "bicycle", "cycle": "bicycle", "motorbike": "motorcycle", "scooter": "motorcycle",
    "automobile": "car", "plane": "airplane", "aeroplane": "airplane", "aircraft": "airplane",
    "lorry": "truck", "ship": "boat", "traffic signal": "traffic light",
    "hydrant": "fire hydrant", "parking metre": "parking meter",
    # carried things
    "rucksack": "backpack", "knapsack": "backpack", "bag": "backpack", "schoolbag": "backpack",
    "school bag": "backpack", "daypack": "backpack", "back pack": "backpack",
    "purse": "handbag", "hand bag": "handbag", "luggage": "suitcase", "trolley": "suitcase",
    "necktie": "tie", "brolly": "umbrella", "parasol": "umbrella",
    # sport
    "ball": "sports ball", "football": "sports ball", "soccer ball": "sports ball",
    "basketball": "sports ball", "tennis ball": "sports ball", "volleyball": "sports ball",
    "bat": "baseball bat", "glove": "baseball glove", "mitt": "baseball glove",
    "racket": "tennis racket", "racquet": "tennis racket", "ski": "skis",
    # kitchen and food
    "water bottle": "bottle", "glass": "wine glass", "wineglass": "wine glass",
    "mug": "cup", "coffee cup": "cup", "teacup": "cup", "tea cup": "cup",
    "doughnut": "donut", "hotdog": "hot dog", "sandwiches": "sandwich",
    "microwave oven": "microwave", "stove": "oven", "cooker": "oven",
    "fridge": "refrigerator", "freezer": "refrigerator", "icebox": "refrigerator",
    "basin": "sink", "washbasin": "sink", "kitchen sink": "sink",
    # furniture
    "sofa": "couch", "settee": "couch", "loveseat": "couch",
    "armchair": "chair", "stool": "chair", "seat": "chair",
    "plant": "potted plant", "houseplant": "potted plant", "house plant": "potted plant",
    "flowerpot": "potted plant", "flower pot": "potted plant", "pot plant": "potted plant",
    "flowers": "potted plant",
    "table": "dining table", "dinner table": "dining table", "kitchen table": "dining table",
    "desk": "dining table",
    "loo": "toilet", "lavatory": "toilet", "wc": "toilet", "commode": "toilet",
    # electronics
    "television": "tv", "telly": "tv", "tv set": "tv", "tele": "tv", "monitor": "tv",
    "screen": "tv", "tvmonitor": "tv",
    "notebook computer": "laptop", "computer": "laptop", "macbook": "laptop",
    "computer mouse": "mouse", "remote control": "remote", "tv remote": "remote",
    "controller": "remote", "clicker": "remote",
    "computer keyboard": "keyboard", "phone": "cell phone", "cellphone": "cell phone",
    "mobile": "cell phone", "mobile phone": "cell phone", "smartphone": "cell phone",
    "iphone": "cell phone",
    # other household
    "novel": "book", "notebook": "book", "alarm clock": "clock", "wall clock": "clock",
    "flower vase": "vase", "scissor": "scissors", "hair dryer": "hair drier",
    "hairdryer": "hair drier", "blow dryer": "hair drier", "tooth brush": "toothbrush",
}

# Room words: not detector labels, but they carry meaning for similarity_to_text().
ROOM_TERMS: Tuple[str, ...] = ("kitchen", "living room", "bedroom", "bathroom", "office",
                               "hallway", "dining room", "garage")

# Words that never name an object: instruction verbs, articles, pronouns, relations.
STOPWORDS = frozenset("""
a an the my your our his her their its this that these those some any
find go goto to get fetch bring me show take head move drive navigate look search for locate
where whereis what which is are was be can could would you please i we want need see spot
in on at of off by near nearby next beside behind under underneath below above over top into
onto inside outside with and or from toward towards around room thing object one there here
it now then robot okay ok hey up down left right front back side close far
""".split())

_IRREGULAR = {"mice": "mouse", "people": "person", "men": "man", "women": "woman",
              "children": "child", "knives": "knife", "teeth": "tooth", "geese": "goose",
              "skis": "skis", "scissors": "scissors", "glasses": "glass", "buses": "bus",
              "couches": "couch", "benches": "bench", "boxes": "box", "sheep": "sheep"}

_WORD = re.compile(r"[a-z0-9]+")
_MAX_PHRASE = 3
MAX_TEXT_CHARS = 500     # an instruction, not a document: longer text is refused
FUZZY_MIN_LEN = 5        # shorter words are matched exactly only
SUGGEST_CUTOFF = 0.6
LOOSE_CUTOFF = 0.45
_SUGGEST_WORDS = 8       # content words probed for suggestions after a failed lookup
_QUOTE_CHARS = 60        # an error quotes at most this much of the text


def max_edits(length: int) -> int:
    """Edits a fuzzy match may need for a word of this length (0: exact only)."""
    return 0 if length < FUZZY_MIN_LEN else 1 if length < 10 else 2


def edit_distance(a: str, b: str, limit: int) -> int:
    """Optimal-string-alignment distance (a swap of neighbours is one edit), or limit + 1
    as soon as it must exceed limit."""
    if abs(len(a) - len(b)) > limit:
        return limit + 1
    prev2: List[int] = []
    prev = list(range(len(b) + 1))
    for i in range(1, len(a) + 1):
        cur = [i] + [0] * len(b)
        for j in range(1, len(b) + 1):
            cost = 0 if a[i - 1] == b[j - 1] else 1
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                cur[j] = min(cur[j], prev2[j - 2] + 1)
        if min(cur) > limit:
            return limit + 1
        prev2, prev = prev, cur
    return prev[-1]


def _quote(text: str) -> str:
    return repr(text) if len(text) <= _QUOTE_CHARS else \
        "%r... (%d characters)" % (text[:_QUOTE_CHARS - 15], len(text))


def _check_text(text: object) -> str:
    if not isinstance(text, str):
        raise TypeError("vocabulary: expected text, got %s" % type(text).__name__)
    if len(text) > MAX_TEXT_CHARS:
        raise ValueError("vocabulary: the text is %d characters long, at most %d are read; "
                         "name the object to find in a short sentence"
                         % (len(text), MAX_TEXT_CHARS))
    return text


class ResolvedLabel(str):
    """A detector label (a str: it compares, hashes and prints as the label) that also
    says how the text named it.

    how: "exact" (the label, its plural or spaced form), "synonym" (an everyday word for
    it, "telly"), or "fuzzy" (a typo-tolerant guess the user should hear about: "tablet"
    read as "table"). said: the user's words; term: the known phrase they matched.
    """

    def __new__(cls, label: str, said: str = "", term: str = "",
                how: str = "exact") -> "ResolvedLabel":
        obj = str.__new__(cls, label)
        obj.said, obj.term, obj.how = said or label, term or label, how
        return obj

    @property
    def label(self) -> str:
        return str.__str__(self)

    @property
    def fuzzy(self) -> bool:
        return self.how == "fuzzy"

    def describe(self) -> str:
        """For the user: "tv", "telly -> tv", "tablet -> dining table (fuzzy)"."""
        if self.how == "exact":
            return self.label
        return "%s -> %s%s" % (self.said, self.label, " (fuzzy)" if self.fuzzy else "")

    def __reduce__(self):  # pickles (and copies) with its provenance
        return (ResolvedLabel, (self.label, self.said, self.term, self.how))


class UnknownObjectError(ValueError):
    """The text names no object the detector knows; .candidates holds close labels."""

    def __init__(self, message: str, candidates: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.candidates = list(candidates)


def normalise(text: str) -> List[str]:
    """Lower-case word tokens; possessives and punctuation dropped."""
    return _WORD.findall(text.lower().replace("'s ", " ").replace("\u2019s ", " "))


def singular(word: str) -> str:
    if word in _IRREGULAR:
        return _IRREGULAR[word]
    if len(word) > 4 and word.endswith("ies"):
        return word[:-3] + "y"
    if len(word) > 4 and word.endswith(("ches", "shes", "sses", "xes")):
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith("ss"):
        return word[:-1]
    return word


class Mention:
    """A span of the text that names a term (label, synonym or room word)."""

    __slots__ = ("start", "end", "term", "label", "fuzzy")

    def __init__(self, start: int, end: int, term: str, label: Optional[str],
                 fuzzy: bool) -> None:
        self.start, self.end, self.term, self.label, self.fuzzy = start, end, term, label, fuzzy

    def __repr__(self) -> str:
        return "Mention(%r -> %r%s)" % (self.term, self.label, ", fuzzy" if self.fuzzy else "")


class Vocabulary:
    """Detector labels with synonyms, fuzzy lookup and embedding similarity."""

    def __init__(self, labels: Sequence[str], synonyms: Optional[Dict[str, str]] = None,
                 vectors: Optional[Dict[str, np.ndarray]] = None,
                 context_terms: Iterable[str] = ROOM_TERMS) -> None:
        labels = [str(lb).strip().lower() for lb in labels]
        if not labels or any(not lb for lb in labels):
            raise ValueError("vocabulary: expected a non-empty list of non-empty labels")
        self.labels: List[str] = labels
        label_set = set(labels)
        syn = SYNONYMS if synonyms is None else synonyms
        # phrase -> label (None for a room word)
        self._phrases: Dict[str, Optional[str]] = {}
        for term in context_terms:
            self._phrases[term] = None
        for term, label in syn.items():
            if label in label_set:
                self._phrases[term] = label
        for label in labels:
            self._phrases[label] = label
        self._vectors: Dict[str, np.ndarray] = dict(vectors or {})
        # fuzzy candidates by length, labels first, then synonyms, then room words (ties)
        rank = {p: (0 if p == lb else 1 if lb is not None else 2)
                for p, lb in self._phrases.items()}
        self._fuzzy_by_len: Dict[int, List[str]] = {}
        for p in sorted((p for p in self._phrases if len(p) >= FUZZY_MIN_LEN),
                        key=lambda p: rank[p]):
            self._fuzzy_by_len.setdefault(len(p), []).append(p)

    # --- loading ------------------------------------------------------------------------

    @classmethod
    def load(cls, labels: Optional[Sequence[str]] = None,
             embeddings_path: Optional[str] = DEFAULT_EMBEDDINGS_PATH) -> "Vocabulary":
        """Labels (default: models/coco.names) with the shipped embeddings, if a path is given.

        Raises ValueError naming the file when the embeddings file is missing or malformed.
        """
        if labels is None:
            labels = coco_names()
        vectors: Dict[str, np.ndarray] = {}
        if embeddings_path:
            vectors = read_embeddings(resolve_path(embeddings_path))
        vocab = cls(labels, vectors=vectors)
        missing = [lb for lb in vocab.labels if lb not in vectors]
        if embeddings_path and missing:
            log.warning("vocabulary: no embedding for %d label(s): %s; similarity() with them "
                        "raises", len(missing), ", ".join(missing[:10]))
        return vocab

    @classmethod
    def from_settings(cls, perception: object,
                      labels: Optional[Sequence[str]] = None) -> "Vocabulary":
        """From settings.perception: its label file (unless the detector's own labels are
        given, e.g. Detector.names) and its embeddings file."""
        if labels is None and getattr(perception, "labels_path", ""):
            path = resolve_path(getattr(perception, "labels_path"))
            try:
                labels = read_label_file(path)
            except LabelFileError as exc:
                raise ValueError("perception.labels_path: cannot read labels (%s)"
                                 % exc) from None
        return cls.load(labels, getattr(perception, "embeddings_path", "") or None)

    # --- lookup -------------------------------------------------------------------------

    def __contains__(self, label: object) -> bool:
        return label in self._phrases and self._phrases[label] == label

    def mentions(self, text: str) -> List[Mention]:
        """Every term the text names, in order (a fuzzy word only where no exact phrase)."""
        return list(self._scan(normalise(_check_text(text))))

    def _scan(self, words: List[str]) -> Iterator[Mention]:
        """Mentions left to right, lazily: resolve() stops at the first object."""
        i = 0
        while i < len(words):
            hit = self._exact_at(words, i)
            if hit is not None:
                n, term = hit
                yield Mention(i, i + n, term, self._phrases[term], False)
                i += n
                continue
            w, term, n = words[i], None, 1
            if w not in STOPWORDS and len(w) >= FUZZY_MIN_LEN:
                term = self._fuzzy(w) or self._fuzzy(singular(w))
                if term is None and i + 1 < len(words) and \
                        self._exact_at(words, i + 1) is None:  # "potted plnat"
                    term, n = self._fuzzy(w + " " + words[i + 1]), 2
            if term is not None:
                yield Mention(i, i + n, term, self._phrases[term], True)
                i += n
            else:
                i += 1

    def _fuzzy(self, word: str) -> Optional[str]:
        """The known phrase starting with word's letter within max_edits(len(word)) of
        it (fewest edits), or None."""
        limit = max_edits(len(word))
        best, best_d = None, limit + 1
        for n in range(len(word) - limit, len(word) + limit + 1):
            for key in self._fuzzy_by_len.get(n, ()):
                if key[0] != word[0]:
                    continue  # typos rarely hit the first letter; random letters do
                d = edit_distance(word, key, best_d - 1)
                if d < best_d:
                    best, best_d = key, d
                    if d == 1:
                        break  # (0 is an exact match, found before)
        return best

    def _exact_at(self, words: List[str], i: int) -> Optional[Tuple[int, str]]:
        for n in range(min(_MAX_PHRASE, len(words) - i), 0, -1):
            span = words[i:i + n]
            phrase = " ".join(span)
            if phrase in self._phrases:
                return n, phrase
            phrase = " ".join(span[:-1] + [singular(span[-1])])
            if phrase in self._phrases:
                return n, phrase
            joined = "".join(span)  # "back pack" / "tooth brush" written apart or together
            if n > 1 and joined in self._phrases:
                return n, joined
        return None

    def resolve(self, text: str) -> ResolvedLabel:
        """The detector label of the first object the text names, as a ResolvedLabel (a
        str) saying how it was matched.

        Raises UnknownObjectError (a ValueError) listing close labels when there is none,
        ValueError when the text is longer than MAX_TEXT_CHARS.
        """
        words = normalise(_check_text(text))
        for m in self._scan(words):
            if m.label is None:
                continue  # a room word
            said = " ".join(words[m.start:m.end])
            how = "fuzzy" if m.fuzzy else "exact" if m.term == m.label or \
                m.term.replace(" ", "") == m.label.replace(" ", "") else "synonym"
            if m.fuzzy:
                log.info("vocabulary: read %r as %r (%s)", said, m.term, m.label)
            return ResolvedLabel(m.label, said, m.term, how)
        raise self._unknown(text)

    def candidates(self, text: str, n: int = 5) -> List[str]:
        """Labels whose names or synonyms look closest to the content words of text."""
        words = [w for w in normalise(_check_text(text)) if w not in STOPWORDS]
        words = list(itertools.islice(dict.fromkeys(words), _SUGGEST_WORDS))
        phrase = " ".join(words)
        keys = [k for k, lb in self._phrases.items() if lb is not None]
        scored: Dict[str, float] = {}
        for cutoff in (SUGGEST_CUTOFF, LOOSE_CUTOFF):  # loosen only when nothing is close
            for probe in ([phrase] if len(words) > 1 else []) + words:
                if not probe:
                    continue
                for k in difflib.get_close_matches(probe, keys, n=10, cutoff=cutoff):
                    label = self._phrases[k]
                    r = difflib.SequenceMatcher(None, probe, k).ratio()
                    if label is not None and r > scored.get(label, 0.0):
                        scored[label] = r
            if scored:
                break
        return [lb for lb, _ in sorted(scored.items(), key=lambda kv: -kv[1])][:n]

    def _unknown(self, text: str) -> UnknownObjectError:
        words = [w for w in normalise(text) if w not in STOPWORDS]
        what = " ".join(words) or text.strip() or "(empty)"
        close = self.candidates(text)
        if close:
            hint = "did you mean: %s?" % ", ".join(close)
        else:
            shown = self.labels[:12]
            hint = "no label is close; the detector knows: %s%s" % (
                ", ".join(shown), ", ... (%d labels)" % len(self.labels)
                if len(self.labels) > len(shown) else "")
        if what == text.strip():
            where = ""
        else:
            where = " in %s" % _quote(text)
        return UnknownObjectError("unknown object %s%s: the detector cannot see it; %s"
                                  % (_quote(what), where, hint), close)

    # --- similarity ---------------------------------------------------------------------

    @property
    def has_embeddings(self) -> bool:
        return bool(self._vectors)

    def embedding(self, label: str) -> np.ndarray:
        """Unit embedding (float32) of a label, synonym (its label's) or room word."""
        key = " ".join(normalise(label)) if isinstance(label, str) else ""
        if not self._vectors:
            raise ValueError("vocabulary: no embeddings loaded (perception.embeddings_path; "
                             "build them with models/build_label_embeddings.py)")
        target = self._phrases.get(key) or key  # synonym -> label; room word -> itself
        vec = self._vectors.get(target)
        if vec is None:
            raise UnknownObjectError("vocabulary: no embedding for %r (known: the %d "
                                     "detector labels, their synonyms and room words)"
                                     % (label, len(self.labels)), self.candidates(str(label)))
        return vec.copy()

    def similarity(self, a: str, b: str) -> float:
        """Cosine similarity of two labels' embeddings, in [-1, 1]."""
        return float(np.dot(self.embedding(a), self.embedding(b)))

    def text_embedding(self, text: str) -> np.ndarray:
        """Unit mean embedding of the known terms in text (no text encoder on the robot)."""
        vecs = [self.embedding(m.label or m.term) for m in self.mentions(text)]
        if not vecs:
            raise UnknownObjectError("vocabulary: %r contains no known object or room word, "
                                     "so it has no embedding (the runtime has no text "
                                     "encoder)" % text, self.candidates(text))
        v = np.mean(vecs, axis=0)
        return (v / max(float(np.linalg.norm(v)), 1e-12)).astype(np.float32)

    def similarity_to_text(self, text: str, label: str) -> float:
        """Sim(q, l): cosine between free text (its known terms) and a label."""
        return float(np.dot(self.text_embedding(text), self.embedding(label)))


def read_embeddings(path: str) -> Dict[str, np.ndarray]:
    """term -> unit float32 vector from the .npz of models/build_label_embeddings.py."""
    if not os.path.isfile(path):
        raise ValueError("perception.embeddings_path: %s does not exist (build it with "
                         "models/build_label_embeddings.py)" % path)
    try:
        with np.load(path, allow_pickle=False) as data:
            terms = [str(t) for t in data["terms"]]
            mat = np.asarray(data["vectors"], dtype=np.float32)
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError("perception.embeddings_path: %s is not a label embeddings file "
                         "(expected arrays 'terms' and 'vectors'): %s" % (path, exc)) from None
    if mat.ndim != 2 or mat.shape[0] != len(terms) or not np.all(np.isfinite(mat)):
        raise ValueError("perception.embeddings_path: %s: 'vectors' must be a finite %d x D "
                         "matrix, got shape %s" % (path, len(terms), mat.shape))
    norms = np.linalg.norm(mat, axis=1, keepdims=True)
    if np.any(norms == 0.0):
        raise ValueError("perception.embeddings_path: %s has zero vectors" % path)
    mat = mat / norms  # float16 storage loses the exact unit norm
    return {t: mat[i] for i, t in enumerate(terms)}
