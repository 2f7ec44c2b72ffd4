"""Errors that name what was wrong, so callers can relabel them without parsing text.

``ArgumentError`` is what a constructor raises for one bad argument: it keeps the owner
(``"FEM"``, ``"PongParams"``), the argument's name and its value as attributes. The
experiment layer maps ``name`` to its config key (``optimizer.std``) without reading the
message.
"""

from __future__ import annotations

from typing import Any


class ArgumentError(ValueError):
    """One bad constructor argument: ``owner``, ``name``, ``value`` and ``why`` as attributes."""

    def __init__(self, owner: str, name: str, value: Any, why: str) -> None:
        self.owner, self.name, self.value, self.why = owner, name, value, why
        super().__init__(f"{owner}: {name} {why}, got {value!r}")


class ConfigError(ValueError):
    """A config value the experiment cannot run with; the message starts with the dotted key
    (``task.image_size=0: must be an integer >= 3``)."""

    def __init__(self, key: str, value: Any, why: str) -> None:
        self.key, self.value, self.why = key, value, why
        super().__init__(f"{key}={value!r}: {why}")
