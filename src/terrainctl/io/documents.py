"""Documents: JSON and TOML files checked against the JSON Schemas in ``schemas/``.

Every file a user writes by hand (``terrainctl.toml``, ``features.toml``, a manifest, a
route) and every JSON file terrainctl writes for another command (a model card, a report,
a controller) is read here; errors name the file and the first offending value.
"""

from __future__ import annotations

import json
import tomllib
from functools import cache
from pathlib import Path
from typing import Any

from terrainctl.errors import ConfigError, TerrainctlError


def schema_dir() -> Path:
    """Where the JSON Schemas live: inside the installed package, or the repo's ``schemas/``."""
    packaged = Path(__file__).resolve().parent.parent / "schemas"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[3] / "schemas"


@cache
def load_schema(name: str) -> dict[str, Any]:
    """The JSON Schema ``schemas/<name>.schema.json``."""
    schema: dict[str, Any] = json.loads((schema_dir() / f"{name}.schema.json").read_text())
    return schema


def validate(document: Any, schema_name: str, where: Path) -> None:
    """Raise ConfigError naming the file and the first offending value."""
    import jsonschema  # ~0.2 s of imports: only when a document is read

    validator = jsonschema.Draft202012Validator(load_schema(schema_name))
    errors = sorted(validator.iter_errors(document), key=lambda e: list(e.absolute_path))
    if errors:
        err = errors[0]
        at = "/".join(str(p) for p in err.absolute_path) or "(top level)"
        msg = f"{where}: {at}: {err.message} (see schemas/{schema_name}.schema.json)"
        raise ConfigError(msg)


def read_document(
    path: Path,
    schema_name: str | None,
    what: str,
    *,
    label: str | None = None,
    missing: str | None = None,
    error: type[TerrainctlError] = ConfigError,
    toml: bool | None = None,
) -> dict[str, Any]:
    """A JSON or TOML file (``toml``, else by suffix), validated against its schema.

    Errors name ``label`` (default: the path) and ``what`` the file should have been;
    ``missing`` is the message (with its fix) for a file that does not exist.
    """
    where = label or str(path)
    try:
        text = path.read_text(encoding="utf-8")
        is_toml = path.suffix == ".toml" if toml is None else toml
        doc = tomllib.loads(text) if is_toml else json.loads(text)
    except FileNotFoundError:
        raise error(missing or f"{where}: no such file") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, json.JSONDecodeError) as err:
        msg = f"{where}: not a readable {what} ({err})"
        raise error(msg) from None
    if not isinstance(doc, dict):
        msg = f"{where}: not a {what} (expected an object at the top level)"
        raise error(msg)
    if schema_name is not None:
        validate(doc, schema_name, path)
    return doc


def read_toml(path: Path) -> dict[str, Any]:
    """A TOML file as a dict (ConfigError naming the file when it is not valid TOML)."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        msg = f"{path}: not valid TOML ({err})"
        raise ConfigError(msg) from None
