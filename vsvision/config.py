"""Validation of configuration mappings (TOML files) with pydantic.

Models derive from :class:`Strict`: unknown keys, wrong types, NaN and infinities are rejected.
:func:`validate` turns pydantic's report into a one-line :class:`~vsvision.errors.ConfigError`
naming the file and the dotted key at fault.
"""

from __future__ import annotations

from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .errors import ConfigError

M = TypeVar("M", bound=BaseModel)
#: Three floats (a point, a vector, roll-pitch-yaw), as config files write them.
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class Strict(BaseModel):
    """Base of every config model: frozen, no extra keys, no NaN/inf, no type coercion."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True, frozen=True)


def _key_path(loc: tuple, data: object) -> str:
    """Dotted key of a pydantic error location, without the tags of tagged unions (a location
    part that is not a key of the data at that level)."""
    parts: list[str] = []
    node = data
    for p in loc:
        if isinstance(node, dict) and p in node:
            parts.append(str(p))
            node = node[p]
        elif isinstance(node, list) and isinstance(p, int) and p < len(node):
            parts[-1:] = [f"{parts[-1]}[{p}]"] if parts else [f"[{p}]"]
            node = node[p]
        elif isinstance(node, dict) and node.get("type") == p:
            continue                                    # a union's tag
        else:
            parts.append(str(p))
            node = None
    return ".".join(parts)


def _describe(err: dict, data: object = None) -> str:
    loc = _key_path(tuple(err.get("loc", ())), data) or "(top level)"
    msg = err.get("msg", "invalid")
    if err.get("type") == "extra_forbidden":
        return f"unknown key '{loc}'"
    if err.get("type") == "missing":
        return f"missing key '{loc}'"
    value = err.get("input")
    shown = "" if isinstance(value, dict | list) else f" (got {value!r})"
    return f"key '{loc}': {msg}{shown}"


def validate(model: type[M], data: Any, source: str = "<config>") -> M:
    """Validate ``data`` against ``model``.

    Raises
    ------
    ConfigError
        One line: ``"<source>: <what is wrong>"``, naming the first offending key.
    """
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errs = exc.errors()
        more = f" (+{len(errs) - 1} more)" if len(errs) > 1 else ""
        raise ConfigError(f"{source}: {_describe(errs[0], data)}{more}") from None
