"""Typer's option coercion without importing pydantic for plain values.

Typer 0.29 coerces every non-flag parameter value through a pydantic ``TypeAdapter``, so
each command's start-up imports pydantic and builds adapters (0.2-0.6 s). Most values are
None, a str, a Path or a plain decimal number, where the adapter's result is known
without it: those are coerced here. Anything else (ranged numbers, choices, parsers, odd
strings such as ``" 5"`` or ``"1_000"``) goes to typer's own adapter, built on first use,
so results and error messages stay typer's. Installed by :func:`install`; a typer without
the private hook this relies on is left as it is.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

_INT = re.compile(r"-?[0-9]{1,18}")
_FLOAT = re.compile(r"-?[0-9]{1,15}(\.[0-9]{1,15})?")
_UNHANDLED = object()


def plain_value(descriptor: Any, value: Any, param: Any, ctx: Any) -> Any:
    """``value`` coerced as typer's adapter would, or ``_UNHANDLED`` when unsure."""
    info = descriptor.parameter_info
    annotation = descriptor.annotation
    if info.parser is not None or descriptor.file_annotation is not None:
        return _UNHANDLED
    if isinstance(value, list | tuple):
        args: tuple[Any, ...] = getattr(annotation, "__args__", ())
        if getattr(annotation, "__origin__", None) is not list or len(args) != 1:
            return _UNHANDLED
        items = [_leaf(args[0], info, v, param, ctx) for v in value]
        return _UNHANDLED if any(i is _UNHANDLED for i in items) else items
    return _leaf(annotation, info, value, param, ctx)


def _leaf(annotation: Any, info: Any, value: Any, param: Any, ctx: Any) -> Any:
    if annotation is str and type(value) is str:
        return value
    ranged = info.min is not None or info.max is not None
    if annotation is int and not ranged:
        if type(value) is int:
            return value
        if type(value) is str and _INT.fullmatch(value):
            return int(value)
    if annotation is float and not ranged:
        if type(value) is float:
            return value
        if type(value) is str and _FLOAT.fullmatch(value):
            return float(value)
    if annotation is Path and type(value) is str and value and not _path_flags(info):
        from typer._param_types import coerce_cli_path

        return coerce_cli_path(Path(value), info, path_type=Path, param=param, ctx=ctx)
    return _UNHANDLED


def _path_flags(info: Any) -> bool:
    return bool(info.allow_dash or info.path_type is not None or info.resolve_path)


class _Coercion:
    """Stands in for typer's RuntimeParam: plain values here, the rest through typer."""

    def __init__(self, descriptor: Any) -> None:
        self.descriptor = descriptor
        self.typer_param: Any = None

    def coerce(self, value: Any, param: Any, ctx: Any) -> Any:
        if value is None and not (param.multiple or param.nargs == -1):
            return None  # typer's RuntimeParam.coerce: no adapter involved
        if value is None:
            return ()
        if not (isinstance(value, str) and (param.multiple or param.nargs == -1)):
            done = plain_value(self.descriptor, value, param, ctx)
            if done is not _UNHANDLED:
                return done
        if self.typer_param is None:
            from typer._coercion import build_runtime_param

            self.typer_param = build_runtime_param(self.descriptor)
        return self.typer_param.coerce(value, param=param, ctx=ctx)


def install() -> None:
    """Route typer's parameter coercion through :class:`_Coercion` (once per process)."""
    try:
        from typer.core import _TyperParameter
    except ImportError:
        return
    if getattr(_TyperParameter, "_terrainctl_plain", False):
        return
    if not callable(getattr(_TyperParameter, "get_runtime_param", None)):
        return

    def get_runtime_param(self: Any) -> Any:
        if getattr(self, "_runtime_param", None) is None:
            self._runtime_param = _Coercion(self.type_descriptor)
        return self._runtime_param

    setattr(_TyperParameter, "get_runtime_param", get_runtime_param)  # noqa: B010
    setattr(_TyperParameter, "_terrainctl_plain", True)  # noqa: B010
