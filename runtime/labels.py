"""Label files: class names one per line, blank lines and '#' comments ignored.

models/coco.names is the one list of the 80 COCO / YOLOv8 names in class-id order: the
detector, the vocabulary, the knowledge graph and the simulated camera all read it here.
"""
from __future__ import annotations

import os
from typing import List, Tuple

from runtime.paths import MODELS_DIR

COCO_NAMES_PATH = os.path.join(MODELS_DIR, "coco.names")
_COCO_CACHE: List[Tuple[str, ...]] = []


class LabelFileError(ValueError):
    """A label file is missing, unreadable or empty."""


def read_label_file(path: str) -> List[str]:
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        raise LabelFileError("label file %s does not exist" % path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LabelFileError("cannot read label file %s: %s" % (path, exc)) from None
    names = [ln.strip() for ln in lines if ln.strip() and not ln.strip().startswith("#")]
    if not names:
        raise LabelFileError("label file %s lists no class names" % path)
    return names


def coco_names() -> Tuple[str, ...]:
    """The 80 COCO names of the shipped models/coco.names, in class-id order."""
    if not _COCO_CACHE:
        names = read_label_file(COCO_NAMES_PATH)
        if len(names) != 80:
            raise LabelFileError("%s must list the 80 COCO classes, found %d"
                                 % (COCO_NAMES_PATH, len(names)))
        _COCO_CACHE.append(tuple(names))
    return _COCO_CACHE[0]
