"""Data shipped with CAMS: the ``robots/`` and ``missions/`` folders of the source tree.

In a checkout (or an editable install) they are read in place; an installed
wheel carries them as the folders ``cams/config/data/robots`` and ``cams/config/data/missions``
(packages ``cams.config.data.robots`` and ``cams.config.data.missions`` without an
``__init__``, so they are found beside this file rather than through
``importlib.resources``, which cannot name a namespace package's one folder).
"""

from pathlib import Path


def shipped(kind: str) -> Path:
    """Folder of shipped ``robots`` or ``missions`` files."""
    checkout = Path(__file__).resolve().parents[3] / kind
    if (checkout / ".cams-data").is_file():
        return checkout
    return Path(__file__).resolve().parent / kind
