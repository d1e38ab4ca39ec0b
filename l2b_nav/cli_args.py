"""Command-line helpers shared by the verbs."""
from __future__ import annotations

import yaml


def parse_key_values(items: list[str], flag: str) -> dict:
    """``["a=1", "b.c=true"]`` -> ``{"a": 1, "b.c": True}``; values are YAML scalars."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{flag} {item!r} is invalid: expected KEY=VALUE")
        out[key] = yaml.safe_load(value)
    return out
