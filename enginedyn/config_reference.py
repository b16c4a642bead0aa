"""The key reference of ``docs/config.md``, rendered from the config's JSON Schema.

``python -m enginedyn.config_reference [docs/config.md]`` rewrites the part of the file between
:data:`BEGIN` and :data:`END`; ``tests/unit/test_config_reference.py`` fails when it is out of date.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path

from .config import json_schema

BEGIN = "<!-- BEGIN keys: generated from the JSON Schema by `python -m enginedyn.config_reference` -->"
END = "<!-- END keys -->"
_UNIT = re.compile(r"\s*\[([^\[\]]+)\]$")


@dataclass(frozen=True)
class Key:
    """One config key as documented: every field a rendered table cell but ``key``."""

    key: str  # dotted path, e.g. "load.vehicle.mass"
    type: str
    unit: str  # "-" for none
    default: str  # "required", "unset" or the default value
    meaning: str


@dataclass(frozen=True)
class Section:
    """A mapping of keys: ``path`` "" is the top level."""

    path: str
    required: bool
    description: str
    keys: list[Key]


def config_sections(schema: dict | None = None) -> list[Section]:
    """Every section of the config, depth first in schema order, with its scalar and list keys."""
    schema = schema or json_schema()
    sections: list[Section] = []
    _walk(schema, schema, "", True, sections)
    return sections


def config_keys(schema: dict | None = None) -> list[Key]:
    """Every key that holds a value (not a section), in the order of :func:`config_sections`."""
    return [key for section in config_sections(schema) for key in section.keys]


def config_reference_markdown(schema: dict | None = None) -> str:
    """The generated part of ``docs/config.md``: one heading and one key table per section."""
    parts = []
    for section in config_sections(schema):
        title = f"`{section.path}`" if section.path else "Top level"
        status = "" if not section.path else " (required)" if section.required else " (optional)"
        parts.append(f"### {title}{status}\n\n{section.description}\n")
        if section.keys:
            rows = ["| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
            rows += [_row([f"`{k.key}`", k.type, k.unit, k.default, k.meaning]) for k in section.keys]
            parts.append("\n".join(rows) + "\n")
    return "\n".join(parts)


def update(path: str | Path) -> bool:
    """Rewrite the generated part of the markdown file ``path``; True if it changed."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    head, sep, rest = text.partition(BEGIN)
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise ValueError(f"{path}: no {BEGIN!r} ... {END!r} block")
    new = f"{head}{BEGIN}\n\n{config_reference_markdown()}\n{END}{tail}"
    if new != text:
        path.write_text(new, encoding="utf-8")
    return new != text


def _walk(schema: dict, node: dict, path: str, required: bool, sections: list[Section]) -> None:
    keys: list[Key] = []
    children: list[tuple[str, dict, bool]] = []
    for name, prop in node["properties"].items():
        dotted = f"{path}.{name}" if path else name
        target = _section_of(schema, prop)
        if target is not None:
            children.append((dotted, target, name in node.get("required", ())))
        else:
            keys.append(_key(dotted, prop, name in node.get("required", ())))
    sections.append(Section(path, required, node.get("description", ""), keys))
    for dotted, target, child_required in children:
        _walk(schema, target, dotted, child_required, sections)


def _section_of(schema: dict, prop: dict) -> dict | None:
    """The object schema a property refers to (directly or as ``X | None``), else None."""
    for option in [prop, *prop.get("anyOf", [])]:
        ref = option.get("$ref")
        if ref:
            return schema["$defs"][ref.rsplit("/", 1)[-1]]
    return None


def _key(dotted: str, prop: dict, required: bool) -> Key:
    value = _non_null(prop)
    description = prop.get("description") or value.get("description") or value.get("items", {}).get("description", "")
    match = _UNIT.search(description)
    unit = match.group(1) if match else ""
    meaning = description[: match.start()] if match else description
    if "enum" in value:
        meaning += "; one of " + ", ".join(f"`{v}`" for v in value["enum"])
    if required:
        default = "required"
    elif prop.get("default") is None:
        default = "unset"
    else:
        default = f"`{_format(prop['default'])}`"
    return Key(dotted, _type(value), f"`{unit}`" if unit and unit != "dimensionless" else "-", default, meaning)


def _non_null(prop: dict) -> dict:
    """``prop`` without its ``null`` alternative (``X | None`` -> ``X``)."""
    options = prop.get("anyOf", [])
    if len(options) == 2 and {"type": "null"} in options:
        return next(o for o in options if o != {"type": "null"})
    return prop


def _type(value: dict) -> str:
    if value.get("type") == "array":
        item = _type(value["items"])
        return f"list of {'quantities' if item == 'quantity' else item + 's'}"
    if any(o.get("type") == "string" and "quantity" in o.get("description", "") for o in value.get("anyOf", [])):
        return "quantity"
    if "enum" in value:
        return "string"
    return value.get("type", "")


def _format(value: object) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, str):
        return f'"{value}"' if value == "" else value
    return str(value)


def _row(cells: list[str]) -> str:
    """A markdown table row, ``|`` inside a cell escaped (``w|w|`` in a description)."""
    return "| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |"


if __name__ == "__main__":  # pragma: no cover
    target = sys.argv[1] if len(sys.argv) > 1 else "docs/config.md"
    print(f"{target}: {'updated' if update(target) else 'up to date'}")
