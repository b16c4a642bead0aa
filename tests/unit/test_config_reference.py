"""docs/config.md documents every config key of the schema, with its unit and default, and no other."""

import json
import re
from pathlib import Path

import pytest
from pydantic import BaseModel

from enginedyn.config import Config, json_schema
from enginedyn.config_reference import BEGIN, END, config_keys, config_reference_markdown

DOC = Path(__file__).resolve().parents[2] / "docs" / "config.md"
ROW = re.compile(r"^\| `([a-z_.]+)` \| ([^|]*) \| ([^|]*) \| ([^|]*) \| (.*) \|$")


def _leaves(model: type[BaseModel], prefix: str = ""):
    """(dotted key, pydantic field) of every value-holding field, walking the models themselves."""
    for name, field in model.model_fields.items():
        args = [a for a in getattr(field.annotation, "__args__", (field.annotation,)) if a is not type(None)]
        section = next((a for a in args if isinstance(a, type) and issubclass(a, BaseModel)), None)
        if section is not None:
            yield from _leaves(section, f"{prefix}{name}.")
        else:
            yield f"{prefix}{name}", field


LEAVES = list(_leaves(Config))


def _documented() -> dict[str, tuple[str, str, str, str]]:
    rows = {}
    for line in DOC.read_text(encoding="utf-8").splitlines():
        match = ROW.match(line)
        if match:
            assert match.group(1) not in rows, f"{match.group(1)} documented twice"
            rows[match.group(1)] = match.groups()[1:]
    return rows


def test_generated_part_is_up_to_date():
    text = DOC.read_text(encoding="utf-8")
    assert BEGIN in text and END in text
    generated = text.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert generated == config_reference_markdown().strip(), \
        "docs/config.md is out of date: run `python -m enginedyn.config_reference`"


def test_every_schema_key_documented_and_no_other():
    documented = _documented()
    schema_keys = [key for key, _ in LEAVES]
    assert [k.key for k in config_keys()] == schema_keys
    assert set(documented) == set(schema_keys)


def _schema_unit(key: str) -> str | None:
    """The unit of a quantity key as its JSON Schema's string alternative states it, else None."""
    schema = json_schema()
    node = schema
    for part in key.split("."):
        node = node["properties"][part]
        ref = next((o["$ref"] for o in [node, *node.get("anyOf", [])] if "$ref" in o), None)
        if ref:
            node = schema["$defs"][ref.rsplit("/", 1)[-1]]
    found = re.search(r"quantity convertible to ([^\"]+)\"", json.dumps(node))
    return found.group(1) if found else None


@pytest.mark.parametrize("key, field", LEAVES, ids=[key for key, _ in LEAVES])
def test_default_and_unit_documented(key, field):
    _, unit, default, meaning = _documented()[key]
    if field.is_required():
        assert default == "required"
    elif field.default is None:
        assert default == "unset"
    else:
        assert re.fullmatch(r"`[^`]+`", default)
        if isinstance(field.default, float):
            assert float(default.strip("`")) == field.default
    assert meaning.strip()
    stated = _schema_unit(key)
    if stated is not None:
        assert unit == ("-" if stated == "dimensionless" else f"`{stated}`")
    else:
        assert unit == ("`deg`" if key.endswith("_deg") else "-")


def test_keys_named_in_the_text_exist():
    """Every dotted config key the hand-written text names is a key or section of the schema."""
    keys = {key for key, _ in LEAVES}
    names = keys | {".".join(key.split(".")[:i]) for key in keys for i in range(1, key.count(".") + 1)}
    sections = {key.split(".")[0] for key in keys if "." in key}
    text = DOC.read_text(encoding="utf-8").split(BEGIN, 1)[0]
    mentioned = {re.sub(r"(\.\d+)+$", "", m) for m in re.findall(r"`([a-z_]+(?:\.[a-z_0-9]+)+)", text)}
    mentioned = {m for m in mentioned if m.split(".")[0] in sections}
    assert len(mentioned) > 10
    assert mentioned <= names, mentioned - names
