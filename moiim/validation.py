"""Construction-time checks shared by the component configs: errors name the config, the field, the value and
what is allowed."""

from __future__ import annotations

from typing import Any


def check(owner: str, name: str, value: Any, ok: bool, allowed: str) -> None:
    """Raise ``ValueError("{owner}.{name}={value!r} is invalid: {allowed}")`` unless ``ok``."""
    if not ok:
        raise ValueError(f"{owner}.{name}={value!r} is invalid: {allowed}")


def is_int(value: Any) -> bool:
    """An ``int`` that is not a ``bool``."""
    return isinstance(value, int) and not isinstance(value, bool)
