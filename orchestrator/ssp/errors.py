"""The one exception of the SSP layer: a broken or unsupported scenario, one line naming file and element."""
from __future__ import annotations

from typing import Any


class SSPError(Exception):
    """A scenario file is broken or unsupported: one line naming the file and the element.

    Parameters
    ----------
    file : str or Path
        The file at fault (an SSD, an SSV, an FMU or an archive).
    element : str
        The element at fault, e.g. ``<Connection startElement="vehicle" ...> (line 42)``.
    message : str
        What is wrong.
    """

    def __init__(self, file: Any, element: str, message: str) -> None:
        self.file = str(file)
        self.element = element
        self.detail = " ".join(str(message).split())
        super().__init__(f"{self.file}: {self.element}: {self.detail}" if element
                         else f"{self.file}: {self.detail}")
