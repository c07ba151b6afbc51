"""Validation of configuration mappings (TOML files) with pydantic.

Models derive from :class:`Strict`: unknown keys, wrong types, NaN and infinities are rejected.
:func:`validate` turns pydantic's report into a one-line :class:`~vsvision.errors.ConfigError`
naming the file and the dotted key at fault.
"""

from __future__ import annotations

from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from .errors import ConfigError

M = TypeVar("M", bound=BaseModel)


class Strict(BaseModel):
    """Base of every config model: frozen, no extra keys, no NaN/inf, no type coercion."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True, frozen=True)


def _describe(err: dict) -> str:
    loc = ".".join(str(p) for p in err.get("loc", ()) if not isinstance(p, int)) or "(top level)"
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
        raise ConfigError(f"{source}: {_describe(errs[0])}{more}") from None
