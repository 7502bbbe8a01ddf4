"""Where the project's own files live.

GRIP-R is deployed as a checkout (pip install -e .), so models/ and firmware/ sit beside
the runtime package. Relative paths in the config resolve against the project directory,
not the current directory, so the service and a shell in $HOME see the same files.
"""
from __future__ import annotations

import os

PROJECT_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODELS_DIR = os.path.join(PROJECT_DIR, "models")
FIRMWARE_DIR = os.path.join(PROJECT_DIR, "firmware", "rp2040")


def resolve(path: str) -> str:
    """An absolute path for a config path (relative ones are under the project dir)."""
    path = os.path.expanduser(path)
    if os.path.isabs(path):
        return path
    return os.path.join(PROJECT_DIR, path)
