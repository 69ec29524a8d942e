"""Typed YAML files: `load_typed_yaml` reads a file into a dataclass schema with clear errors.

`pydrake.common.yaml.yaml_load_typed` builds the dataclasses; before it, `check_keys` walks the
raw YAML against the schema so that an unknown key or a wrong scalar type is reported with its
dotted path (e.g. `sensor.noise.sigma_disparity_px`) and the file, which yaml_load_typed's own
messages do not give. Drake's tags (`!Rpy`, ...) read as plain mappings for that check.
"""

import dataclasses
import typing
from pathlib import Path

import yaml
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_typed

from bestview_drake.errors import BestviewError


def load_typed_yaml(path: str | Path, schema: type, *, error: type = BestviewError, what: str = "file",
                    reserved: tuple[str, ...] = ("source",)):
    """Reads `path` into an instance of the dataclass `schema`.

    Args:
        error: the BestviewError subclass to raise; messages start with the file's path.
        what: the kind of file, for the "not found" message.
        reserved: fields set by the caller, not to be read from the file.
    """
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {what} not found")
    text = path.read_text()
    try:
        data = yaml.load(text, Loader=DrakeTagLoader)
    except yaml.YAMLError as e:
        raise error(f"{path}: not valid YAML: {e}") from None
    if data is None:
        data, text = {}, "{}"
    if not isinstance(data, dict):
        raise error(f"{path}: expected a mapping of fields at the top level")
    for key in reserved:
        if key in data:
            raise error(f"{path}: unknown key '{key}' (it is set by the loader, not read from the file)")
    check_keys(data, schema, path, prefix="", error=error)
    try:
        return yaml_load_typed(schema=schema, data=text, retain_map_defaults=True)
    except (RuntimeError, ValueError, TypeError) as e:
        raise error(f"{path}: {short_message(e)}") from None


def short_message(error: Exception) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


class DrakeTagLoader(yaml.SafeLoader):
    """A YAML loader that reads Drake's `!Rpy`-style tags as plain mappings (for key checks)."""


DrakeTagLoader.add_multi_constructor(
    "!", lambda loader, suffix, node: loader.construct_mapping(node)
    if isinstance(node, yaml.MappingNode)
    else loader.construct_scalar(node)
)

_SCALARS = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


def check_keys(node: object, schema: type, path: Path, prefix: str, error: type = BestviewError) -> None:
    """Rejects unknown keys and wrong scalar types, naming the dotted field (e.g. sensor.noise.x)."""
    hints = typing.get_type_hints(schema)
    names = {f.name for f in dataclasses.fields(schema)}
    for key, value in node.items():
        dotted = f"{prefix}{key}"
        if key not in names:
            raise error(
                f"{path}: unknown key '{dotted}'; expected one of: {', '.join(sorted(names))}"
            )
        _check_value(value, hints[key], path, dotted, error)


def _check_value(value: object, hint: object, path: Path, dotted: str, error: type) -> None:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is typing.Union:  # Optional[X]
        if value is None:
            return
        hint = next(a for a in args if a is not type(None))
        origin, args = typing.get_origin(hint), typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise error(f"{path}: {dotted}: expected a mapping, got {value!r}")
        check_keys(value, hint, path, prefix=f"{dotted}.", error=error)
    elif hint is Transform:
        if not isinstance(value, dict):
            raise error(
                f"{path}: {dotted}: expected a pose mapping with translation and rotation, got {value!r}"
            )
        unknown = set(value) - {"base_frame", "translation", "rotation"}
        if unknown:
            raise error(
                f"{path}: unknown key '{dotted}.{sorted(unknown)[0]}'; expected translation, rotation"
            )
        translation = value.get("translation", [0, 0, 0])
        if not (isinstance(translation, list) and len(translation) == 3):
            raise error(f"{path}: {dotted}.translation: expected [x, y, z] in metres, got {translation!r}")
        _check_value(translation, list[float], path, f"{dotted}.translation", error)
    elif origin is list:
        if not isinstance(value, list):
            raise error(f"{path}: {dotted}: expected a list, got {value!r}")
        for index, item in enumerate(value):
            _check_value(item, args[0], path, f"{dotted}[{index}]", error)
    elif hint in _SCALARS:
        ok = (
            isinstance(value, bool) if hint is bool
            else isinstance(value, (int, float)) and not isinstance(value, bool) if hint is float
            else isinstance(value, int) and not isinstance(value, bool) if hint is int
            else isinstance(value, str)
        )
        if not ok:
            raise error(f"{path}: {dotted}: expected {_SCALARS[hint]}, got {value!r}")
