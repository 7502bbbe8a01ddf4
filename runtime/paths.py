"""Where the project's own files live.

GRIP-R is deployed as a checkout (pip install -e .), so models/ and firmware/ sit beside
the runtime package. Relative paths in the config resolve against the project directory,
not the current directory, so the service and a shell in $HOME see the same files.
"""
from __future__ import annotations

import os
import shutil
import sys
from typing import Optional

PROJECT_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODELS_DIR = os.path.join(PROJECT_DIR, "models")
FIRMWARE_DIR = os.path.join(PROJECT_DIR, "firmware", "rp2040")


def resolve(path: str) -> str:
    """An absolute path for a config path (relative ones are under the project dir)."""
    path = os.path.expanduser(path)
    if os.path.isabs(path):
        return path
    return os.path.join(PROJECT_DIR, path)


def find_executable(name: str) -> Optional[str]:
    """`name` on PATH, else beside the running interpreter (a venv's bin/ that is not on
    PATH, as under systemd or `.venv/bin/python -m ...`); None when neither has it."""
    found = shutil.which(name)
    if found:
        return found
    beside = os.path.join(os.path.dirname(sys.executable), name)
    return beside if os.path.exists(beside) else None
