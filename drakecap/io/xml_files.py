"""Reading the XML files OpenSim writes (models, set-ups, external loads)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from drakecap.errors import DrakecapError


def parse_xml(path: str | Path) -> ET.Element:
    """The root element, or a one-line error for a missing or broken file."""
    path = Path(path)
    if not path.is_file():
        raise DrakecapError(f"no such file: {path}")
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as error:
        raise DrakecapError(f"{path}: not valid XML ({error})") from None
