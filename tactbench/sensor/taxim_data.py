"""Taxim's real ball-press sets, read from the ``taxim`` wheel (1.4.1, MIT licence).

``pip install 'tactbench[real]'`` installs it; nothing of it is copied into this project. Each
set folder holds ``dataPack.npz`` (the presses), Taxim's own ``polycalib.npz``,
``shadowTable.npz``, ``gelmap.npy`` and ``params.json``.
"""

from __future__ import annotations

import importlib.util
from importlib.resources import files
from pathlib import Path

from tactbench.errors import TactbenchError

TAXIM_VERSION = "1.4.1"
TAXIM_LICENCE = "MIT (taxim wheel; Si and Yuan, Taxim, RA-L 2022)"
# preset -> the wheel's set folder under taxim/calib/
TAXIM_SETS = {"gelsight-r1.5": "gelsight", "gelsight-mini": "gelsight_mini"}


def taxim_available() -> bool:
    """True when the ``taxim`` wheel is installed."""
    return importlib.util.find_spec("taxim") is not None


def taxim_set(name: str) -> Path:
    """The folder of Taxim's real set ``name`` (``gelsight`` or ``gelsight_mini``)."""
    if not taxim_available():
        raise TactbenchError("Taxim's real press sets need the taxim wheel: pip install "
                             "'tactbench[real]'")
    folder = Path(str(files("taxim") / "calib" / name))
    if not (folder / "dataPack.npz").is_file():
        raise TactbenchError(f"the installed taxim wheel has no set {name!r} ({folder}); "
                             f"install taxim=={TAXIM_VERSION}")
    return folder
