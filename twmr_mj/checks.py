"""Value rules: a type, a range and the text an error says it expected, in one object.

The scenario schema (twmr_mj.scenario_schema) is made of these; any module that checks a
number can use the same rule and message (``POSITIVE.require(value, "name", MyError)``)
instead of its own "finite number > 0" test. Numbers must be finite, and ``bool`` never passes
for a number or an integer. This module imports nothing of the package (bottom floor).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

NUMBER = (int, float)


@dataclass(frozen=True)
class Rule:
    """What a value must be, and the text an error says it expected.

    Attributes:
        type_name: the type as the documentation says it (``number``, ``integer``, ``string``...).
        types: the Python types accepted (``bool`` never passes for a number or an integer;
            numbers must also be finite).
        expect: the error's "expected ..." text, or a function giving it (for a text that
            depends on what is installed).
        test: the range or membership test, on a value of the right type; None: any value.
        range: the range as the documentation says it (``> 0``, ``[0, 1]``); "" for none.
        kind: ``value``; ``table`` (a table of keys, each its own Key) or ``free`` (a table of
            any keys, checked elsewhere): the two have their own error texts.
    """

    type_name: str
    types: type | tuple[type, ...]
    expect: str | Callable[[], str]
    test: Callable[[Any], bool] | None = None
    range: str = ""
    kind: str = "value"

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` has the type, is finite (a number) and passes the test."""
        if self.kind != "value":
            return isinstance(value, Mapping)
        ok = isinstance(value, self.types) and not isinstance(value, bool)
        if ok and self.types == NUMBER:
            ok = math.isfinite(value)
        if ok and self.test is not None:
            ok = self.test(value)
        return bool(ok)

    def expectation(self) -> str:
        """The "expected ..." text."""
        return self.expect() if callable(self.expect) else self.expect

    def require(self, value: Any, name: str,
                error: Callable[[str], Exception] = ValueError) -> Any:
        """``value`` if the rule accepts it; else raise ``error("{name} = {value!r}: expected
        ...")``."""
        if not self.accepts(value):
            raise error(f"{name} = {value!r}: expected {self.expectation()}")
        return value

    def error(self, path: str, value: Any) -> str:
        """The message for a value this rule does not accept (without the file's name)."""
        if self.kind == "free":
            return f"key '{path}': expected a table"
        if self.kind == "table":
            return f"key '{path}': expected a table, got {value!r}"
        return f"key '{path}' = {value!r}: expected {self.expectation()}"


def number(*, above: float | None = None, at_least: float | None = None) -> Rule:
    """A finite number, > ``above`` or >= ``at_least`` (or any)."""
    if above is not None:
        lo = above
        return Rule("number", NUMBER, f"a finite number > {above:g}", lambda x: bool(x > lo),
                    f"> {above:g}")
    if at_least is not None:
        least = at_least
        return Rule("number", NUMBER, f"a finite number >= {at_least:g}",
                    lambda x: bool(x >= least), f">= {at_least:g}")
    return Rule("number", NUMBER, "a finite number", range="any")


def integer(*, at_least: int = 0, note: str = "") -> Rule:
    """An integer >= ``at_least``; ``note`` is added to the expectation (``(0 = never)``)."""
    return Rule("integer", int, f"an integer >= {at_least}" + (f" {note}" if note else ""),
                lambda x: bool(x >= at_least), f">= {at_least}")


def one_of(options: Sequence[str]) -> Rule:
    """One of the words ``options``."""
    return Rule("string", str, f"one of {', '.join(options)}", lambda x: x in options,
                " | ".join(options))


def _vec3_nonneg(v: Any) -> bool:
    return len(v) == 3 and all(isinstance(x, NUMBER) and not isinstance(x, bool)
                               and math.isfinite(x) and x >= 0 for x in v)


POSITIVE = number(above=0)
NONNEG = number(at_least=0)
ANY_NUMBER = number()
PROBABILITY = Rule("number", NUMBER, "a probability in [0, 1]", lambda x: bool(0 <= x <= 1),
                   "[0, 1]")
TEXT = Rule("string", str, "a string")
VEC3_NONNEG = Rule("3 numbers", list, "a list of 3 finite numbers >= 0", _vec3_nonneg,
                   ">= 0 each")
TABLE = Rule("table", dict, "a table", kind="table")
FREE_TABLE = Rule("table", dict, "a table", kind="free")
