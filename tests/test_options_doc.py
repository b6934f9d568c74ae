"""docs/options.md against the schemas: every option documented, each default as the schema has it.

The page's tables are written by hand (each option's meaning), so this test reads them and
checks them against the dataclasses of ``torchrl_pmic/experiments/config.py``: an option added
to a schema without a row, a row for an option no example has, or a default that differs from
the schema's fails here.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from torchrl_pmic.experiments.config import (
    MADDPGExperimentConfig,
    MASACExperimentConfig,
    Node,
    QMIXExperimentConfig,
)

PAGE = Path(__file__).resolve().parents[1] / "docs" / "options.md"
SCHEMAS = {"MADDPG": MADDPGExperimentConfig, "QMIX": QMIXExperimentConfig, "MASAC": MASACExperimentConfig}
# | `pmic.alpha` | 0.01 | meaning |   or   | `total_frames` | 640000 (QMIX: 480000) | meaning |
ROW = re.compile(r"^\| `(?P<option>[a-z_][a-z_0-9.]*)` \| (?P<default>[^|]+?) \| .+\|$")
PER_EXAMPLE = re.compile(r"^(?P<common>.+?) \((?P<example>[A-Z]+): (?P<own>[^)]+)\)$")


def schema_defaults(schema: type, path: str = "") -> dict[str, object]:
    """``{dotted option: default}`` of a config dataclass, its nodes followed down."""
    defaults: dict[str, object] = {}
    for option in dataclasses.fields(schema):
        name = f"{path}{option.name}"
        value = option.default_factory() if option.default_factory is not dataclasses.MISSING else option.default
        if isinstance(value, Node):
            defaults.update(schema_defaults(type(value), f"{name}."))
        else:
            defaults[name] = value
    return defaults


def parse_default(text: str):
    """The page's spelling of a default as a value: ``null``, ``true``, ``1e-4``, ``{}``, `` `ou` ``."""
    text = text.strip().strip("`")
    words = {"null": None, "true": True, "false": False, "{}": {}}
    if text in words:
        return words[text]
    for number in (int, float):
        try:
            return number(text)
        except ValueError:
            pass
    return text


def documented() -> dict[str, dict[str, object]]:
    """``{option: {example: the default the page gives it}}`` from the page's tables."""
    rows: dict[str, dict[str, object]] = {}
    in_options_table = False
    for line in PAGE.read_text().splitlines():
        if line.startswith("| option | default | meaning |"):
            in_options_table = True
        elif not line.startswith("|"):
            in_options_table = False
        found = ROW.match(line) if in_options_table else None
        if not found:
            continue
        option, default = found["option"], found["default"]
        assert option not in rows, f"docs/options.md: {option} has two rows"
        own = PER_EXAMPLE.match(default)
        rows[option] = {example: parse_default(default) for example in SCHEMAS}
        if own:
            assert own["example"] in SCHEMAS, f"docs/options.md: {option}: no example {own['example']}"
            rows[option] = {example: parse_default(own["common"]) for example in SCHEMAS}
            rows[option][own["example"]] = parse_default(own["own"])
    return rows


def test_every_option_of_every_example_has_a_row_and_every_row_an_option():
    page = documented()
    options = {option for schema in SCHEMAS.values() for option in schema_defaults(schema)}
    assert sorted(options - set(page)) == [], "options without a row in docs/options.md"
    assert sorted(set(page) - options) == [], "rows in docs/options.md for options no example has"


@pytest.mark.parametrize("example", sorted(SCHEMAS))
def test_the_defaults_on_the_page_are_the_schemas(example):
    page = documented()
    for option, default in schema_defaults(SCHEMAS[example]).items():
        assert page[option][example] == default, (
            f"docs/options.md: {option} ({example}): the schema's default is {default!r}"
        )


def test_the_reader_of_the_page_parses_what_it_claims():
    assert [parse_default(text) for text in ("null", "`ou`", "1e-4", "640000", "{}", "true")] == [
        None,
        "ou",
        0.0001,
        640000,
        {},
        True,
    ]
    assert PER_EXAMPLE.match("640000 (QMIX: 480000)")["own"] == "480000"
