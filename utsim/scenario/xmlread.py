"""Reading UTSim XML by element name, with errors that name file and line."""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

from lxml import etree

from utsim.errors import ScenarioError
from utsim.scenario.values import Source, Vec, coordinate_problem

XSI_TYPE = "{http://www.w3.org/2001/XMLSchema-instance}type"
DATA_DIR = Path(__file__).resolve().parent.parent / "data"
"""Where the package keeps its XML schemas."""


@cache
def schema(name: str) -> etree.XMLSchema:
    """A schema shipped in utsim/data ('scenario.xsd', 'uav_types.xsd')."""
    return etree.XMLSchema(etree.parse(str(DATA_DIR / name)))


def parse_xml(text: bytes, path: str, schema_name: str) -> etree._Element:
    """Parse and validate; the first problem becomes one ScenarioError naming file and line."""
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=True, huge_tree=True)
    try:
        root = etree.fromstring(text, parser)
    except etree.XMLSyntaxError as exc:
        raise ScenarioError(path, exc.lineno, f"not well-formed XML: {exc.msg}") from None
    validator = schema(schema_name)
    if not validator.validate(root):
        error = validator.error_log[0]
        message = error.message.replace(f"attribute '{XSI_TYPE}'", "attribute 'xsi:type'")
        raise ScenarioError(path, error.line, f"{message} (see utsim/data/{schema_name})")
    return root


def local(el: etree._Element) -> str:
    return etree.QName(el).localname if isinstance(el.tag, str) else ""


def children(el: etree._Element, name: str | None = None) -> list[etree._Element]:
    return [c for c in el if isinstance(c.tag, str) and (name is None or local(c) == name)]


class Reader:
    """Typed access to elements the schema has already checked, keeping their lines for errors."""

    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, el: etree._Element | None, what: str) -> ScenarioError:
        return ScenarioError(self.path, el.sourceline if el is not None else None, what)

    def source(self, el: etree._Element) -> Source:
        return Source(self.path, el.sourceline)

    def child(self, el: etree._Element, name: str) -> etree._Element | None:
        found = children(el, name)
        return found[0] if found else None

    def text(self, el: etree._Element, name: str, default: str | None = None) -> str:
        node = self.child(el, name)
        if node is None:
            if default is None:
                raise self.error(el, f"<{local(el)}> needs a <{name}> element")
            return default
        return (node.text or "").strip()

    def number(self, el: etree._Element, what: str) -> float:
        return self._finite((el.text or "").strip(), el, what)

    def attribute_number(self, el: etree._Element, name: str) -> float:
        """A finite number from attribute `name` (the schema's double types admit INF and NaN)."""
        return self._finite((el.get(name) or "").strip(), el, f"<{local(el)} {name}=...>")

    def _finite(self, raw: str, el: etree._Element, what: str) -> float:
        try:
            value = float(raw)
        except ValueError:
            raise self.error(el, f"{what}: expected a number, got {raw!r}") from None
        if not math.isfinite(value):
            raise self.error(el, f"{what}: expected a finite number, got {raw!r}")
        return value

    def optional_number(self, el: etree._Element, name: str, default: float) -> float:
        node = self.child(el, name)
        return default if node is None else self.number(node, f"<{name}>")

    def vector(self, el: etree._Element, what: str) -> Vec:
        x, y, z = (self.coordinate(self.child(el, axis), f"{what} {axis}") for axis in "xyz")
        return (x, y, z)

    def coordinate(self, el: etree._Element, what: str) -> float:
        value = self.number(el, what)
        problem = coordinate_problem(value, what)
        if problem:
            raise self.error(el, problem)
        return value

    def optional_vector(self, el: etree._Element, name: str, default: Vec) -> Vec:
        node = self.child(el, name)
        return default if node is None else self.vector(node, f"<{name}>")
