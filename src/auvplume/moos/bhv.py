"""pHelmIvP behaviour files (.bhv): parsing, logic conditions and hierarchical modes.

The rules follow pHelmIvP's ``Populator_BehaviorSet`` (see moos-ivp-formats.md §4): ``//`` and
``#`` comments, backslash continuation, ``initialize``/``initialize_`` lines, ``Behavior = BHV_X``
blocks whose parameter names are case-insensitive, and ``set MODE = VALUE { conditions } ELSE``
entries evaluated in file order with each result fed to the entries below it.

This is enough to check a mission's flags statically and to drive the mission simulator
(``auvplume.sim.helm``); it is not a replacement for pHelmIvP.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

FLAG_PARAMS = ("runflag", "endflag", "idleflag", "activeflag", "inactiveflag", "spawnflag",
               "configflag", "wptflag", "cycleflag",
               # BHV_OpRegion's, posted once per kind of breach
               "breached_poly_flag", "breached_depth_flag", "breached_altitude_flag", "breached_time_flag")


class BehaviorFileError(ValueError):
    """A .bhv line that cannot be understood; the message names the file and line."""


# --------------------------------------------------------------------------------------------
# Logic conditions (lib_logic): comparisons joined by and/or/not with parentheses.

_TOKEN = re.compile(r"\s*(\(|\)|!=|==|<=|>=|=|<|>|\band\b|\bor\b|\bnot\b|!|&&|\|\||\"[^\"]*\"|[^\s()=!<>&|\"]+)",
                    re.IGNORECASE)


def _tokenize(text: str) -> list[str]:
    tokens, pos = [], 0
    text = text.strip()
    while pos < len(text):
        match = _TOKEN.match(text, pos)
        if not match or match.end() == pos:
            raise ValueError(f"cannot parse condition near {text[pos:]!r}")
        tokens.append(match.group(1))
        pos = match.end()
    return tokens


@dataclass(frozen=True)
class Comparison:
    variable: str
    op: str
    value: str

    def variables(self) -> set[str]:
        return {self.variable}

    def evaluate(self, env: dict[str, object]) -> bool:
        """Undefined variables make every comparison false, as in MOOS-IvP."""
        if self.variable not in env:
            return False
        actual = env[self.variable]
        expected = self.value
        if isinstance(actual, (int, float)) or (_is_number(str(actual)) and _is_number(str(expected))):
            try:
                a, b = float(actual), float(expected)
            except ValueError:
                return self.op == "!="
            return {"=": a == b, "==": a == b, "!=": a != b, "<": a < b, ">": a > b,
                    "<=": a <= b, ">=": a >= b}[self.op]
        a, b = str(actual), str(expected)
        if self.op in ("<", ">", "<=", ">="):
            return {"<": a < b, ">": a > b, "<=": a <= b, ">=": a >= b}[self.op]
        if a.lower() in ("true", "false") or b.lower() in ("true", "false"):
            a, b = a.lower(), b.lower()
        if self.op == "==":  # strFieldMatch: one ':'-separated component matches
            return a == b or b in a.split(":")
        equal = a == b
        return equal if self.op == "=" else not equal


@dataclass(frozen=True)
class BoolOp:
    op: str  # "and" | "or" | "not"
    operands: tuple

    def variables(self) -> set[str]:
        return set().union(*(o.variables() for o in self.operands))

    def evaluate(self, env: dict[str, object]) -> bool:
        if self.op == "not":
            return not self.operands[0].evaluate(env)
        results = (o.evaluate(env) for o in self.operands)
        return all(results) if self.op == "and" else any(results)


def parse_condition(text: str):
    """Parse ``(A = true) or (B != 3)`` into an evaluable tree.

    >>> parse_condition("MODE == SEARCH").evaluate({"MODE": "ACTIVE:SEARCH"})
    True
    """
    tokens = _tokenize(text)
    pos = 0

    def peek():
        return tokens[pos].lower() if pos < len(tokens) else None

    def take():
        nonlocal pos
        pos += 1
        return tokens[pos - 1]

    def expr_or():
        items = [expr_and()]
        while peek() in ("or", "||"):
            take()
            items.append(expr_and())
        return items[0] if len(items) == 1 else BoolOp("or", tuple(items))

    def expr_and():
        items = [expr_not()]
        while peek() in ("and", "&&"):
            take()
            items.append(expr_not())
        return items[0] if len(items) == 1 else BoolOp("and", tuple(items))

    def expr_not():
        if peek() in ("not", "!"):
            take()
            return BoolOp("not", (expr_not(),))
        if peek() == "(":
            take()
            inner = expr_or()
            if peek() != ")":
                raise ValueError(f"missing ')' in condition {text!r}")
            take()
            return inner
        if pos + 3 > len(tokens):
            raise ValueError(f"incomplete condition {text!r}")
        variable, op = take(), take()
        if op not in ("=", "==", "!=", "<", ">", "<=", ">="):
            raise ValueError(f"expected a comparison operator in {text!r}, got {op!r}")
        words = [take().strip('"')]
        # unquoted values may hold several words: "MISSION = complete" or "X = a b"
        while pos < len(tokens) and peek() not in ("and", "or", "&&", "||", ")"):
            words.append(take().strip('"'))
        return Comparison(variable, op, " ".join(words))

    tree = expr_or()
    if pos != len(tokens):
        raise ValueError(f"unexpected {tokens[pos]!r} in condition {text!r}")
    return tree


def _is_number(text: str) -> bool:
    try:
        float(text)
    except (TypeError, ValueError):
        return False
    return True


# --------------------------------------------------------------------------------------------
# File structure

@dataclass
class Behavior:
    type: str
    params: list[tuple[str, str]] = field(default_factory=list)  # lower-case names, file order
    line: int = 0

    def get(self, name: str, default: str | None = None) -> str | None:
        for key, value in self.params:
            if key == name:
                return value
        return default

    def get_all(self, name: str) -> list[str]:
        return [value for key, value in self.params if key == name]

    @property
    def name(self) -> str:
        return self.get("name", self.type)

    def conditions(self) -> list:
        return [parse_condition(text) for text in self.get_all("condition")]

    def flags(self) -> list[tuple[str, str, str]]:
        """(kind, variable, value) for every flag parameter, e.g. ('endflag', 'DEPLOY', 'false')."""
        found = []
        for kind in FLAG_PARAMS:
            for text in self.get_all(kind):
                variable, _, value = text.partition("=")
                found.append((kind, variable.strip(), value.strip()))
        return found


@dataclass
class ModeEntry:
    variable: str
    value: str
    conditions: list[str]
    else_value: str | None
    line: int = 0

    def parsed_conditions(self) -> list:
        return [parse_condition(text) for text in self.conditions]


@dataclass
class BehaviorFile:
    path: Path | None
    initialize: list[tuple[str, str, bool]] = field(default_factory=list)  # var, value, deferred
    modes: list[ModeEntry] = field(default_factory=list)
    behaviors: list[Behavior] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @classmethod
    def load(cls, path, defines: dict[str, str] | None = None) -> "BehaviorFile":
        """Read a .bhv file, expanding nsplug macros first (``#include``, ``$(VAR)``…)."""
        from auvplume.moos.nsplug import preprocess

        path = Path(path)
        return cls.parse(preprocess(path, defines or {}), path)

    @classmethod
    def parse(cls, text: str, path: Path | None = None) -> "BehaviorFile":
        result = cls(path)
        lines = _logical_lines(text)
        i = 0

        def fail(lineno: int, why: str):
            raise BehaviorFileError(f"{path or '<bhv>'}:{lineno}: {why}")

        while i < len(lines):
            lineno, line = lines[i]
            lower = line.lower()
            if lower.startswith(("initialize ", "initialize_ ", "initialize\t", "initialize_\t")):
                deferred = lower.startswith("initialize_")
                for assignment in line.split(None, 1)[1].split(","):
                    variable, eq, value = assignment.partition("=")
                    if not eq:
                        fail(lineno, f"initialize needs VAR = value, got {assignment!r}")
                    result.initialize.append((variable.strip(), value.strip(), deferred))
                i += 1
            elif re.match(r"behaviou?r\s*=", lower):
                kind = line.split("=", 1)[1].strip().rstrip("{").strip()
                behavior = Behavior(kind, line=lineno)
                i += 1
                if i < len(lines) and lines[i][1] == "{":
                    i += 1
                elif not line.rstrip().endswith("{"):
                    fail(lineno, f"Behavior = {kind} must be followed by a {{ block")
                while i < len(lines) and lines[i][1] != "}":
                    plineno, pline = lines[i]
                    name, eq, value = pline.partition("=")
                    if not eq:
                        fail(plineno, f"expected 'param = value' in {kind}, got {pline!r}")
                    behavior.params.append((name.strip().lower(), value.strip()))
                    i += 1
                if i >= len(lines):
                    fail(lineno, f"Behavior = {kind} block is not closed")
                result.behaviors.append(behavior)
                i += 1
            elif lower.startswith("set "):
                body = line[4:]
                variable, eq, value = body.partition("=")
                if not eq:
                    fail(lineno, f"expected 'set VAR = VALUE {{', got {line!r}")
                value = value.strip()
                inline_open = value.endswith("{")
                value = value.rstrip("{").strip()
                i += 1
                if not inline_open:
                    if i < len(lines) and lines[i][1] == "{":
                        i += 1
                    else:
                        fail(lineno, "a mode entry needs a { condition block }")
                conditions = []
                while i < len(lines) and not lines[i][1].startswith("}"):
                    conditions.extend(c.strip() for c in lines[i][1].split(";") if c.strip())
                    i += 1
                if i >= len(lines):
                    fail(lineno, f"mode entry {value} is not closed")
                else_value = lines[i][1][1:].strip() or None
                i += 1
                if else_value is None and i < len(lines) and lines[i][0] == lines[i - 1][0] + 1 \
                        and re.fullmatch(r"[A-Za-z0-9_\-]+", lines[i][1]) \
                        and lines[i][1].lower() not in ("set",):
                    else_value = lines[i][1]
                    i += 1
                result.modes.append(ModeEntry(variable.strip(), value, conditions, else_value, lineno))
            elif line == "{":
                # a block whose Behavior line was commented out: pHelmIvP skips it too
                while i < len(lines) and lines[i][1] != "}":
                    i += 1
                result.warnings.append(f"{path or '<bhv>'}:{lineno}: block without a Behavior line skipped")
                i += 1
            else:
                fail(lineno, f"unexpected line {line!r}")
        return result

    def evaluate_modes(self, env: dict[str, object]) -> dict[str, str]:
        """Values of the mode variables for the variables in ``env`` (ModeSet::evaluate)."""
        values: dict[str, str] = {}
        for entry in self.modes:
            scope = {**env, **values}
            conditions = entry.parsed_conditions()
            prefix_conditions = [c for c in conditions if entry.variable in c.variables()]
            prefix = ""
            for condition in prefix_conditions:
                if isinstance(condition, Comparison) and condition.op == "=":
                    prefix = condition.value
            if all(c.evaluate(scope) for c in conditions):
                chosen = entry.value
            elif entry.else_value and all(c.evaluate(scope) for c in prefix_conditions):
                chosen = entry.else_value
            else:
                continue
            values[entry.variable] = f"{prefix}:{chosen}" if prefix else chosen
        return values

    def variables_read(self) -> set[str]:
        """Every MOOS variable the helm reads: conditions, mode conditions and ``updates``."""
        names: set[str] = set()
        for behavior in self.behaviors:
            for condition in behavior.conditions():
                names |= condition.variables()
            names.update(behavior.get_all("updates"))
            for reset in behavior.get_all("duration_reset"):
                names.add(reset.partition("=")[0].strip())
        for entry in self.modes:
            for condition in entry.parsed_conditions():
                names |= condition.variables()
        mode_vars = {entry.variable for entry in self.modes}
        return names - mode_vars

    def variables_written(self) -> set[str]:
        """Every MOOS variable the helm writes: initialize lines, flags and mode variables."""
        names = {variable for variable, _, _ in self.initialize}
        names |= {entry.variable for entry in self.modes}
        for behavior in self.behaviors:
            names |= {variable for _, variable, _ in behavior.flags()}
        return names


def _logical_lines(text: str) -> list[tuple[int, str]]:
    """Trimmed, comment-free lines with continuations joined; braces split onto their own lines."""
    out: list[tuple[int, str]] = []
    pending, start = "", 0
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("//", 1)[0].strip()
        if line.startswith("#"):
            line = ""
        if pending:
            line = pending + " " + line
        elif line:
            start = number
        if line.endswith("\\"):
            pending = line[:-1].strip()
            continue
        pending = ""
        if not line:
            continue
        start = start or number
        if line.startswith("{") and line != "{":
            out.append((start, "{"))
            line = line[1:].strip()
        balanced = "{" in line and "}" in line  # a value such as STATUS={"a":1}
        if line.endswith("{") and line != "{" and not balanced and not line.lower().startswith("set "):
            out.append((start, line[:-1].strip()))
            out.append((start, "{"))
        elif line.endswith("}") and line != "}" and not line.startswith("}") and not balanced:
            out.append((start, line[:-1].strip()))
            out.append((start, "}"))
        else:
            out.append((start, line))
        start = 0
    return out
