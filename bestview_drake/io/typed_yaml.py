"""Typed YAML files: `load_typed_yaml` reads a file into a dataclass schema with clear errors.

`pydrake.common.yaml.yaml_load_typed` builds the dataclasses; before it, the raw YAML is read
with PyYAML and checked against the schema so that every mistake is reported with the file and
its dotted path (e.g. `sensor.noise.sigma_disparity_px`), which yaml_load_typed's own messages do
not give:

- a file that is not UTF-8 text, or not YAML;
- a key given twice in one mapping (PyYAML and Drake would both keep the last value silently);
- an unknown key, a wrong scalar type, NaN where a number is expected;
- a rotation that is not one of Drake's tagged forms (`!Rpy {deg: [...]}`, `!AngleAxis {...}`),
  e.g. a 3 x 3 matrix (Drake asserts on it).

The steps are separate functions so that a caller can merge overlays onto the raw mapping in
between (`read_yaml_file`, `merge_yaml`, `load_typed_data`), as the scenario's command-line
overrides do. Drake's tags (`!Rpy`, ...) read as `TaggedMapping`s, which keep the tag, so that a
merged mapping dumps back to the same YAML (`dump_yaml`).
"""

import dataclasses
import math
import typing
from collections.abc import Mapping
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
    data = read_yaml_file(path, error=error, what=what)
    return load_typed_data(data, schema, str(path), error=error, reserved=reserved)


def read_yaml_file(path: str | Path, *, error: type = BestviewError, what: str = "file") -> dict:
    """The top-level mapping of a YAML file (tags kept as TaggedMapping); {} for an empty file."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {what} not found")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[:e.start].count(b"\n") + 1
        raise error(f"{path}: line {line}: not UTF-8 text (byte 0x{raw[e.start]:02x}); "
                    "save the file as UTF-8") from None
    return parse_yaml(text, str(path), error=error)


def parse_yaml(text: str, where: str, *, error: type = BestviewError) -> dict:
    """The top-level mapping of YAML text; `where` (a file) starts the error messages."""
    try:
        data = yaml.load(text, Loader=DrakeTagLoader)
    except DuplicateKeyError as e:
        raise error(f"{where}: line {e.line}: {e}") from None
    except yaml.YAMLError as e:
        raise error(f"{where}: not valid YAML: {_yaml_message(e)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise error(f"{where}: expected a mapping of fields at the top level")
    return data


def load_typed_data(data: dict, schema: type, where: str, *, error: type = BestviewError,
                    reserved: tuple[str, ...] = ()):
    """An instance of `schema` from a mapping read by `read_yaml_file` (and maybe merged).

    Args:
        where: the source for the messages, a file (or a file and its overlays).
        reserved: fields set by the caller, not to be read from the mapping.
    """
    for key in reserved:
        if key in data:
            raise error(f"{where}: unknown key '{key}' (it is set by the loader, not read from the file)")
    check_keys(data, schema, where, prefix="", error=error)
    try:
        return yaml_load_typed(schema=schema, data=dump_yaml(data), retain_map_defaults=True)
    except (RuntimeError, ValueError, TypeError) as e:
        raise error(f"{where}: {short_message(e)}") from None


def merge_yaml(base: Mapping, overlay: Mapping) -> dict:
    """`base` with `overlay` merged on top, as a new mapping (neither argument changes).

    A mapping in both (untagged in the overlay) is merged key by key; anything else in the
    overlay (a number, a list, a tagged mapping such as `!Rpy {...}`) replaces the base's value.
    """
    merged = dict(base)
    for key, value in overlay.items():
        below = merged.get(key)
        if isinstance(value, Mapping) and not isinstance(value, TaggedMapping) and isinstance(below, Mapping) \
                and not isinstance(below, TaggedMapping):
            merged[key] = merge_yaml(below, value)
        else:
            merged[key] = value
    return merged


def dump_yaml(data: Mapping) -> str:
    """YAML text of a mapping read by `read_yaml_file` (tags written back, no anchors)."""
    return yaml.dump(dict(data), Dumper=_TagDumper, sort_keys=False)


def short_message(error: Exception) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


def _yaml_message(error: yaml.YAMLError) -> str:
    """PyYAML's message on one line ("while parsing ... line 3, column 5: expected ...")."""
    return " ".join(str(error).split())


class TaggedMapping(dict):
    """A mapping read with a local tag (`!Rpy {deg: [0, 0, 30]}`); `tag` is "!Rpy"."""

    def __init__(self, tag: str, items: Mapping):
        super().__init__(items)
        self.tag = tag


class DuplicateKeyError(yaml.YAMLError):
    """A key given twice in one mapping; `line` is the second one's (from 1)."""

    def __init__(self, message: str, line: int):
        super().__init__(message)
        self.line = line


class DrakeTagLoader(yaml.SafeLoader):
    """A YAML loader that reads Drake's `!Rpy`-style tags as TaggedMappings and rejects a key
    given twice in one mapping (keys brought in by a `<<: *anchor` merge may be overridden)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            first_line = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                if key in first_line:
                    raise DuplicateKeyError(f"key '{key}' given twice (first on line {first_line[key]})",
                                            key_node.start_mark.line + 1)
                first_line[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


def _construct_tagged(loader: DrakeTagLoader, suffix: str, node):
    if isinstance(node, yaml.MappingNode):
        return TaggedMapping(f"!{suffix}", loader.construct_mapping(node, deep=True))
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_scalar(node)


DrakeTagLoader.add_multi_constructor("!", _construct_tagged)


class _TagDumper(yaml.SafeDumper):
    def ignore_aliases(self, data):
        return True


_TagDumper.add_representer(TaggedMapping, lambda dumper, data: dumper.represent_mapping(data.tag, dict(data)))

_SCALARS = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}

#: Drake's rotation forms (`pydrake.common.schema.Rotation`) and their fields.
_ROTATIONS = {"!Rpy": {"deg"}, "!AngleAxis": {"angle_deg", "axis"}, "!Identity": set(), "!Uniform": set()}
_ROTATION_FORMS = "!Rpy {deg: [roll, pitch, yaw]} or !AngleAxis {angle_deg: a, axis: [x, y, z]}"


def check_keys(node: Mapping, schema: type, path: str | Path, prefix: str, error: type = BestviewError) -> None:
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


def _check_value(value: object, hint: object, path: str | Path, dotted: str, error: type) -> None:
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
        _check_transform(value, path, dotted, error)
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
        if hint is float and math.isnan(value):
            raise error(f"{path}: {dotted}: expected a finite number, got nan")


def _check_transform(value: object, path: str | Path, dotted: str, error: type) -> None:
    """A pose mapping {translation: [x, y, z], rotation: !Rpy {...}}: keys, sizes, no NaN."""
    if not isinstance(value, dict) or isinstance(value, TaggedMapping):
        raise error(f"{path}: {dotted}: expected a pose mapping with translation and rotation, got {value!r}")
    unknown = set(value) - {"base_frame", "translation", "rotation"}
    if unknown:
        raise error(f"{path}: unknown key '{dotted}.{sorted(unknown)[0]}'; expected translation, rotation")
    translation = value.get("translation", [0, 0, 0])
    if not (isinstance(translation, list) and len(translation) == 3):
        raise error(f"{path}: {dotted}.translation: expected [x, y, z] in metres, got {translation!r}")
    _check_value(translation, list[float], path, f"{dotted}.translation", error)
    if "rotation" not in value:
        return
    rotation = value["rotation"]
    if isinstance(rotation, dict) and not isinstance(rotation, TaggedMapping):
        rotation = TaggedMapping("!Identity", rotation)  # untagged: Drake's first form (yaml_dump_typed writes {})
        if rotation:
            raise error(f"{path}: {dotted}.rotation: expected {_ROTATION_FORMS} (the tag names the form), "
                        f"got {dict(rotation)!r} without a tag")
    if not isinstance(rotation, TaggedMapping) or rotation.tag not in _ROTATIONS:
        got = ("a list (a rotation matrix is not read)" if isinstance(rotation, list)
               else f"{rotation.tag} {dict(rotation)!r}" if isinstance(rotation, TaggedMapping) else repr(rotation))
        raise error(f"{path}: {dotted}.rotation: expected {_ROTATION_FORMS}, got {got}")
    unknown = set(rotation) - _ROTATIONS[rotation.tag]
    if unknown:
        raise error(f"{path}: unknown key '{dotted}.rotation.{sorted(unknown)[0]}' of {rotation.tag}; "
                    f"expected {', '.join(sorted(_ROTATIONS[rotation.tag])) or 'none'}")
    for key, size, unit in (("deg", 3, "[roll, pitch, yaw] in degrees"), ("axis", 3, "[x, y, z]")):
        if key in rotation:
            numbers = rotation[key]
            if not (isinstance(numbers, list) and len(numbers) == size):
                raise error(f"{path}: {dotted}.rotation.{key}: expected {unit}, got {numbers!r}")
            _check_value(numbers, list[float], path, f"{dotted}.rotation.{key}", error)
    if "angle_deg" in rotation:
        _check_value(rotation["angle_deg"], float, path, f"{dotted}.rotation.angle_deg", error)
