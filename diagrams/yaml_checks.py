"""Reading YAML documents against a schema of dataclasses (the Scenario's):
the checks `diagrams.scenario.LoadScenario` runs before Drake's yaml_load_typed,
so that an unknown or duplicate key, a null, a value of the wrong type or an
unknown variant tag is refused with a `ScenarioError` naming its dotted path.

A field whose type is a Union of dataclasses (Scenario.controller) is written
as a tagged mapping (`controller: !SampledRobust {sampling_period: 0.002}`),
untagged for the Union's first member; `UniqueKeyLoader` reads the tagged
mapping as a `TaggedMapping`, `TaggedDumper` writes it back.
"""

import dataclasses
import types
import typing

import yaml

__all__ = [
    "ScenarioError",
    "UniqueKeyLoader",
    "TaggedMapping",
    "DuplicateKeyError",
    "TaggedDumper",
    "CheckYamlValue",
    "CheckYamlMapping",
    "MergeMappings",
]


class ScenarioError(ValueError, RuntimeError):
    """A scenario file or string that cannot be loaded; the message starts with
    the file name (when loading a file), names the key and the value. It is also
    a RuntimeError, what yaml_load_typed raised for such errors before."""


class UniqueKeyLoader(yaml.SafeLoader):
    """A SafeLoader that refuses a key given twice in one mapping (PyYAML keeps
    the last one silently)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            lines = {}
            for key_node, _ in node.value:
                # "<<" merges (which explicit keys may override) are no duplicates.
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    if key in lines:
                        raise DuplicateKeyError(key, line, lines[key])
                    lines[key] = line
                except TypeError:
                    continue  # An unhashable key; SafeLoader itself refuses it.
        return super().construct_mapping(node, deep=deep)


@dataclasses.dataclass
class TaggedMapping:
    """A tagged YAML mapping (`!SampledRobust {sampling_period: 0.002}`): one
    variant of a field whose type is a Union of dataclasses."""

    tag: str
    value: dict


def _ConstructTaggedMapping(loader, tag: str, node) -> TaggedMapping:
    # `tag` is what follows the "!"; Drake's yaml_load_typed reads a tagged
    # mapping only (`!PdLike {}`, not a bare `!PdLike`).
    if not isinstance(node, yaml.MappingNode):
        raise ScenarioError(
            f"!{tag} at line {node.start_mark.line + 1} tags a "
            f"{type(node).__name__[:-4].lower()}; a tag names the variant of a "
            f"mapping (e.g. controller: !{tag} {{}})"
        )
    return TaggedMapping(tag, loader.construct_mapping(node, deep=True))


UniqueKeyLoader.add_multi_constructor("!", _ConstructTaggedMapping)


class TaggedDumper(yaml.SafeDumper):
    """A SafeDumper that writes a TaggedMapping value as its tagged mapping."""


TaggedDumper.add_representer(
    TaggedMapping, lambda dumper, tagged: dumper.represent_mapping(
        f"!{tagged.tag}", tagged.value
    )
)  # fmt: skip


class DuplicateKeyError(Exception):
    def __init__(self, key, line: int, first: int):
        super().__init__(
            f"duplicate key {key!r} at line {line} (first given at line {first})"
        )


def _SchemaFields(schema) -> dict:
    """{name: type} of a dataclass, or of a Drake struct bound for YAML (as
    SimulatorConfig is, with its `__fields__`)."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema) if f.init}
    return {field.name: field.type for field in schema.__fields__}


def _TypeName(schema) -> str:
    if _IsVariantUnion(schema):
        tags = ", ".join(f"!{member.__name__}" for member in typing.get_args(schema))
        return f"tagged mapping ({tags})"
    if typing.get_origin(schema) is list:
        return f"list of {_TypeName(typing.get_args(schema)[0])}s"
    return {float: "number", int: "integer", bool: "boolean", str: "string"}.get(
        schema, f"mapping of {getattr(schema, '__name__', schema)} keys"
    )


def CheckYamlValue(path: str, value, schema) -> None:
    """Raises a ScenarioError naming `path` (a dotted key path) if the parsed
    YAML `value` cannot be read as `schema` (the conversions yaml_load_typed
    makes are accepted: int to float, numeric strings to numbers)."""
    if _IsVariantUnion(schema) and value is not None:
        return _CheckYamlVariant(path, value, typing.get_args(schema))
    if isinstance(value, TaggedMapping):
        raise ScenarioError(f"{path}: the tag !{value.tag} is not expected here")
    if typing.get_origin(schema) in (typing.Union, types.UnionType) and not (
        _IsVariantUnion(schema)
    ):
        options = [a for a in typing.get_args(schema) if a is not type(None)]
        if value is None and len(options) < len(typing.get_args(schema)):
            return
        (schema,) = options
    if value is None:
        raise ScenarioError(
            f"{path}: null is not allowed; give a {_TypeName(schema)} or leave "
            f"{path} out to keep its default"
        )
    if typing.get_origin(schema) is list:
        if not isinstance(value, list):
            raise ScenarioError(f"{path}: {value!r} is not a {_TypeName(schema)}")
        (item_schema,) = typing.get_args(schema)
        for i, item in enumerate(value):
            CheckYamlValue(f"{path}[{i}]", item, item_schema)
        return
    if schema in (float, int):
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            raise ScenarioError(f"{path}: {value!r} is not a {_TypeName(schema)}")
        if isinstance(value, float) and schema is int and not value.is_integer():
            raise ScenarioError(f"{path}: {value!r} is not an integer")
        if isinstance(value, str):
            try:
                schema(value)
            except ValueError:
                raise ScenarioError(
                    f"{path}: {value!r} is not a {_TypeName(schema)}"
                ) from None
        return
    if schema is bool:
        if not (isinstance(value, bool) or value in ("true", "false")):
            raise ScenarioError(f"{path}: {value!r} is not a boolean (true or false)")
        return
    if schema is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{path}: {value!r} is not a string")
        return
    CheckYamlMapping(path, value, schema)


def _IsVariantUnion(schema) -> bool:
    """Whether `schema` is a Union of dataclasses (a tagged field)."""
    return typing.get_origin(schema) in (typing.Union, types.UnionType) and all(
        dataclasses.is_dataclass(member) for member in typing.get_args(schema)
    )


def _CheckYamlVariant(path: str, value, variants: tuple) -> None:
    """`value` is a mapping tagged with one of `variants`' names (untagged:
    the first variant)."""
    tags = {variant.__name__: variant for variant in variants}
    if isinstance(value, TaggedMapping):
        if value.tag not in tags:
            raise ScenarioError(
                f"{path}: !{value.tag} is not one of the tags "
                f"{', '.join(f'!{tag}' for tag in tags)}"
            )
        return CheckYamlMapping(path, value.value, tags[value.tag])
    if isinstance(value, dict):
        return CheckYamlMapping(path, value, variants[0])
    example = f"!{variants[-1].__name__} {{}}"
    raise ScenarioError(
        f"{path}: {value!r} is not a tagged mapping of one of "
        f"{', '.join(f'!{tag}' for tag in tags)} (e.g. {path}: {example})"
    )


def CheckYamlMapping(path: str, value, schema) -> None:
    fields = _SchemaFields(schema)
    if not isinstance(value, dict):
        what = f"{path}: {value!r} is" if path else "the document is"
        raise ScenarioError(f"{what} not a mapping of {schema.__name__} keys")
    for key, item in value.items():
        # yaml_load_typed drops top-level keys starting with "_" (for anchors).
        if not path and isinstance(key, str) and key.startswith("_"):
            continue
        key_path = f"{path}.{key}" if path else str(key)
        if key not in fields:
            keys = f"the keys {', '.join(fields)}" if fields else "no keys"
            raise ScenarioError(
                f"{key_path}: unknown key; {schema.__name__} has {keys}"
            )
        CheckYamlValue(key_path, item, fields[key])


def MergeMappings(data: dict, overrides: dict) -> dict:
    """`data` with `overrides` merged in: mappings key by key, anything else
    (lists included) replaced whole."""
    merged = dict(data)
    for key, value in overrides.items():
        base = merged.get(key)
        if isinstance(value, TaggedMapping) and isinstance(base, TaggedMapping):
            # The same variant: its keys merged; another one: replaced whole.
            same = value.tag == base.tag
            fields = MergeMappings(base.value, value.value) if same else value.value
            merged[key] = TaggedMapping(value.tag, fields)
        elif isinstance(value, dict) and isinstance(base, dict):
            merged[key] = MergeMappings(base, value)
        else:
            merged[key] = value
    return merged
