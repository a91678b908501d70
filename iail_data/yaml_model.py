"""Reading a reviewed YAML description (robot spec, ingest contract, world file) into its pydantic model, with every
problem reported as one line that names the file and the field."""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import BaseModel, ValidationError

from iail_data.errors import IailError


def first_error_line(path: Path, err: ValidationError) -> str:
    """pydantic's first error as `FILE: field 'a.b': message (+N more)`."""
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
    msg = first["msg"].removeprefix("Value error, ")
    more = f" (+{err.error_count() - 1} more)" if err.error_count() > 1 else ""
    return f"{path}: field '{loc}': {msg}{more}"


def load_yaml_model[M: BaseModel](path: Path | str, model: type[M], error: type[IailError], what: str) -> M:
    """Parse `path` as YAML and validate it as `model`; problems raise `error` with one line (`what` names the kind
    of file in the not-found message: "robot spec", "contract", "world")."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: no such {what} file") from None
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(raw, dict):
        raise error(f"{path}: expected a mapping of fields, got {type(raw).__name__}")
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        raise error(first_error_line(path, exc)) from None
