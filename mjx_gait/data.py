"""Where the bundled data lives: the robot's MJCF and the restitution calibration table.

In a wheel the repository's ``xml/`` is installed as ``mjx_gait/xml/``; in a
source checkout (or an editable install) it is the ``xml/`` beside the package.
Imports nothing but the standard library.
"""

from __future__ import annotations

from pathlib import Path

ROBOT_FILE = "biped.xml"


def data_dir() -> Path:
    """Folder of the bundled MJCF and calibration (``xml/``)."""
    here = Path(__file__).resolve().parent
    for cand in (here / "xml", here.parent / "xml"):
        if (cand / ROBOT_FILE).is_file():
            return cand
    raise FileNotFoundError(f"bundled {ROBOT_FILE} not found under {here}")


def default_xml_path() -> str:
    """Path of the bundled ``biped.xml`` (works installed editable or not)."""
    return str(data_dir() / ROBOT_FILE)
