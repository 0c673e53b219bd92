"""nsplug: MOOS-IvP's mission-template expander (:func:`preprocess`) and its command line.

    auvplume nsplug input_file output_file [OPTIONS] [MACRO=VAL | MACRO] ...

As in nsplug, the input file is the first argument and the output file the second; every
other argument is an option or a macro (``MACRO=VAL``, or ``MACRO`` alone: defined, empty).
``#include`` files are looked up in the current directory, then in each ``--path``, whichever
file includes them. Supported options:

  -f, --force          overwrite the output file without asking
  -p DIR, --path=DIRS  more directories (``:``-separated) to search for #include files
  -l, --lenient        expand the defined macros of a line that also has undefined ones
  -s, --strict         an undefined macro (outside a // comment) fails the expansion
  -t, --terminal       print the expansion instead of writing the output file
  -x, --xfile          read input_file + "x" instead when it exists
  --tag=TAG            expand only the <tag><TAG> section of the input file
  --macros=FILE        read MACRO=VAL lines from FILE (``#`` and ``//`` lines skipped)
  -v, --version        print the version;   -h, --help  this text

Not supported: ``-i``/``--interactive`` and ``-I``/``--impatient`` (undefined macros are
reported, never prompted for). Unlike nsplug, warnings and errors go to stderr, and a macro
that refers to itself is an error naming it (nsplug runs out of memory). Exit status 0 on
success, 1 on any error (nothing is written then).
"""
from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

from auvplume.moos.mission import ConfigError, SourceLine

# nsplug marks "#define NAME" and a bare NAME argument (no value) with this literal; it expands to "".
DEFINED = "<defined>"

# The longest line macro expansion may make (nsplug has no bound and runs out of memory).
_MAX_LINE = 1_000_000


class _Expander:
    """nsplug's expansion state: the macro table and the #ifdef mode stack (shared by includes).

    ``search_path`` is nsplug's include path: ``#include NAME`` opens the first ``DIR/NAME``
    that exists, for DIR in order, whichever file the line is in (nsplug's ``m_path``, "."
    first, then every ``--path``)."""

    _MACRO = re.compile(r"([$%])\(([^()=:]*?)(?:(:?=)([^()]*))?\)")
    _REFERENCE = re.compile(r"[$%]\(([^()=:]*?)(?::?=[^()]*)?\)")

    def __init__(self, defines: dict[str, str], search_path, lenient: bool, strict: bool = False):
        self.macros: dict[str, str] = {str(k): str(v) for k, v in defines.items()}
        self.search_path = [str(p) for p in search_path]
        self.lenient = lenient
        self.strict = strict
        self.modes: list[str] = ["top"]
        self.warnings: list[str] = []
        self._cyclic: set[str] | None = None

    # -- conditions ------------------------------------------------------------------------
    def _value(self, name: str) -> str:
        return self.macros.get(name, "")

    def _check_ifdef(self, entry: str, where: str) -> bool:
        disj, conj = "||" in entry, "&&" in entry
        if disj and conj:
            self.warnings.append(f"{where}: mixed || and && in #ifdef evaluates to false")
            return False
        if conj:
            for clause in entry.split("&&"):
                name, _, value = clause.strip().partition(" ")
                value = value.strip()
                if value == "":
                    if name not in self.macros:
                        return False
                # nsplug also accepts a value that is itself the name of a macro with the
                # same value (so an undefined name matches an empty one): kept for conformance.
                elif self._value(name) != value and self._value(name) != self._value(value):
                    return False
            return True
        for clause in entry.split("||"):
            name, _, value = clause.strip().partition(" ")
            value = value.strip()
            if name not in self.macros:
                continue
            if value == "":
                if self.macros[name] != "":
                    return True
            elif self.macros[name] == value or self.macros[name] == self._value(value):
                return True
        return False

    def _check_ifndef(self, entry: str) -> bool:
        names = entry.split()
        return bool(names) and all(self._value(n) == "" for n in names)

    def _skipping(self) -> bool:
        if any(m in ("ifdefno", "ifdefnomore", "elseno", "ifndefno") for m in self.modes):
            return True
        return self.modes[-1] not in ("top", "ifdefyes", "elseyes", "ifndefyes")

    def _set_mode(self, mode: str) -> None:
        if len(self.modes) > 1:
            self.modes[-1] = mode

    # -- macros ----------------------------------------------------------------------------
    def _cycle_through(self, name: str) -> list[str] | None:
        """The chain of macro references from ``name`` back to itself, if there is one."""
        if self._cyclic is None:
            self._cyclic = set()
            graph = {k: set(self._REFERENCE.findall(v)) & self.macros.keys() for k, v in self.macros.items()}
            for start in graph:
                seen, frontier = set(), list(graph[start])
                while frontier:
                    node = frontier.pop()
                    if node == start:
                        self._cyclic.add(start)
                        break
                    if node not in seen:
                        seen.add(node)
                        frontier.extend(graph[node])
            self._graph = graph
        if name not in self._cyclic:
            return None
        chain, node = [name], name
        while True:  # walk to the first macro already on the chain (a cycle exists)
            node = next(n for n in sorted(self._graph[node]) if n in self._cyclic)
            chain.append(node)
            if node == name or chain.count(node) > 1:
                return chain

    def expand_line(self, line: str, where: str) -> str:
        """Expand $(X), %(X) and their default forms; nsplug leaves a line with an undefined
        macro untouched unless lenient. A macro that refers to itself, or a line that grows
        past _MAX_LINE characters, is a ConfigError naming the macro and the line (nsplug
        itself doubles such a line on each of its 100 passes until memory runs out)."""
        subs = 0

        def repl(m: re.Match) -> str:
            nonlocal subs
            sigil, name, op, default = m.group(1), m.group(2), m.group(3), m.group(4)
            if name in self.macros:
                cycle = self._cycle_through(name)
                if cycle:
                    raise ConfigError(f"{where}: macro {name} refers to itself "
                                      f"({' -> '.join(cycle)}); expanding it never ends")
                value = self.macros[name]
                if value == DEFINED:
                    value = ""
                if op == ":=" and value == "":
                    value = default
            elif op:
                value = default
            else:
                return m.group(0)
            subs += 1
            if len(value) > _MAX_LINE:
                raise ConfigError(f"{where}: expanding macro {name} makes the line longer than {_MAX_LINE} characters")
            return value.upper() if sigil == "%" else value

        new = line
        for _ in range(100):  # nsplug's cap on substitutions per line
            before = subs
            new = self._MACRO.sub(repl, new)
            if len(new) > _MAX_LINE:
                raise ConfigError(f"{where}: expanding the macros of this line makes it longer than "
                                  f"{_MAX_LINE} characters")
            if subs == before:
                break
        if "$(" in new or "%(" in new:
            commented = line.lstrip().startswith("//")
            if not commented:
                self.warnings.append(f"{where}: undefined macro in: {line.strip()}")
                if self.strict:
                    raise ConfigError(f"{where}: undefined macro (strict): {line.strip()}")
            if not self.lenient:
                return line
        return new

    # -- files -----------------------------------------------------------------------------
    def _find_include(self, name: str) -> Path | None:
        for base in self.search_path:
            candidate = Path(f"{base}/{name}")  # nsplug joins with "/": an absolute NAME is inside DIR too
            if candidate.is_file():
                return candidate
        return None

    def expand_file(self, path: Path, stack: tuple[Path, ...], tag: str | None = None) -> list[SourceLine]:
        """The lines of ``path`` as nsplug reads them: split at each newline, so a file that ends
        with one gives a last, empty line (nsplug's fileBuffer)."""
        try:
            raw = path.read_text(encoding="utf-8", errors="surrogateescape").split("\n")
        except OSError as exc:
            raise ConfigError(f"cannot read mission file {path}: {exc.strerror}") from exc
        tag = _strip_chevrons(tag) if tag else None
        current_tag, tag_found = "", False
        out: list[SourceLine] = []
        for lineno, text in enumerate(raw, start=1):
            where = f"{path}:{lineno}"
            stripped = text.replace("\t", " ").strip()
            if stripped.startswith("<tag>"):  # nsplug drops tag lines, tagged include or not
                current_tag = _strip_chevrons(stripped[len("<tag>"):].strip())
                tag_found = tag_found or current_tag == tag
                continue
            if tag and (current_tag != tag or stripped.startswith("#")):
                continue  # a tagged include takes its section's plain lines only
            word, _, rest = stripped.partition(" ")
            rest = rest.strip()
            if word == "#ifdef":
                self.modes.append("ifdefyes" if self._check_ifdef(rest, where) else "ifdefno")
            elif word == "#elseifdef":
                mode = self.modes[-1]
                if mode not in ("ifdefyes", "ifdefno", "ifdefnomore"):
                    raise ConfigError(f"{where}: dangling #elseifdef")
                if mode == "ifdefyes":
                    self._set_mode("ifdefnomore")
                elif mode == "ifdefno" and self._check_ifdef(rest, where):
                    self._set_mode("ifdefyes")
            elif word == "#else":
                mode = self.modes[-1]
                if mode == "top":
                    raise ConfigError(f"{where}: dangling #else")
                if mode in ("ifdefyes", "ifndefyes"):
                    self._set_mode("elseno")
                elif mode in ("ifdefno", "ifndefno"):
                    self._set_mode("elseyes")
            elif word == "#ifndef":
                self.modes.append("ifndefyes" if self._check_ifndef(rest) else "ifndefno")
            elif word == "#endif":
                if len(self.modes) == 1:
                    raise ConfigError(f"{where}: #endif with no open #ifdef or #ifndef")
                self.modes.pop()
            elif self._skipping():
                continue
            elif word == "#include":
                out.extend(self._include(rest, stack, where))
            elif word == "#define":
                self._define(rest, where)
            else:
                out.append(SourceLine(self.expand_line(text, where), path, lineno))
        if tag and not tag_found:
            raise ConfigError(f"{path}: no <tag><{tag}> section")
        return out

    def _include(self, rest: str, stack: tuple[Path, ...], where: str) -> list[SourceLine]:
        spec = self.expand_line(rest, where).strip()
        tag = None
        head, _, last = spec.rpartition(" ")
        if head and len(last) > 2 and last[0] == "<" and last[-1] == ">":
            spec, tag = head.strip(), last
        if len(spec) >= 2 and spec[0] == spec[-1] == '"':
            spec = spec[1:-1]
        target = self._find_include(spec)
        if target is None:
            looked = ", ".join(self.search_path)
            raise ConfigError(f"{where}: #include file {spec!r} not found (looked in {looked})")
        key = target.resolve()
        if key in stack:
            raise ConfigError(f"{where}: #include loop: {spec!r} includes itself")
        return self.expand_file(target, stack + (key,), tag)

    def _define(self, rest: str, where: str) -> None:
        name, _, value = " ".join(rest.split()).partition(" ")
        if len(name) > 3 and name.startswith("$(") and name.endswith(")"):
            name = name[2:-1]
        if not name:
            raise ConfigError(f"{where}: #define needs a macro name")
        self.macros[name] = value if value else DEFINED
        self._cyclic = None


def _strip_chevrons(text: str) -> str:
    return text[1:-1] if len(text) >= 2 and text[0] == "<" and text[-1] == ">" else text


def expand_lines(path, defines=None, include_path=(), lenient=False, *, search_path=None, strict=False,
                 tag=None) -> tuple[list[SourceLine], list[str]]:
    """The expanded lines of ``path`` and the warnings; ``search_path`` (default: the folder of
    ``path``, then ``include_path``) is where ``#include`` looks, ``tag`` picks one section."""
    path = Path(path)
    if search_path is None:
        search_path = [path.parent, *include_path]
    expander = _Expander(defines or {}, search_path, lenient, strict)
    lines = expander.expand_file(path, (path.resolve(),), tag)
    return lines, expander.warnings


def preprocess(path, defines: dict[str, str] | None = None, *, include_path=(), lenient: bool = False) -> str:
    """The nsplug expansion of ``path`` with ``defines`` (``NAME=value``; ``""`` = defined empty),
    as ``nsplug`` run in the folder of ``path`` with ``--path`` for each of ``include_path``.

    Like nsplug, every ``#include`` (in any file) is looked up in that folder, then in
    ``include_path``, not next to the including file; each file's lines are its text split at
    newlines, so a file ending with a newline leaves an empty line. Raises ConfigError for
    missing includes, include loops, self-referring macros and dangling ``#else``/``#endif``.
    """
    lines, _ = expand_lines(path, defines, include_path, lenient)
    return "".join(line.text + "\n" for line in lines)


# --------------------------------------------------------------------------------------------
# `auvplume nsplug`: the command line

PROG = "nsplug"


def _say(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr)


def _read_macro_file(path: str, macros: dict[str, str]) -> None:
    """nsplug's --macros file: NAME=VALUE lines, quotes stripped, earlier macros expanded."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="surrogateescape")
    except OSError as exc:
        raise ConfigError(f"cannot read macro file {path}: {exc.strerror}") from exc
    for line in text.split("\n"):
        line = line.strip()
        if not line or line.startswith("#") or line.startswith("//"):
            continue
        name, _, value = line.partition("=")
        value = value.strip()
        if len(value) >= 2 and value[0] == value[-1] == '"':
            value = value[1:-1]
        for known, known_value in macros.items():
            value = value.replace(f"$({known})", "" if known_value == DEFINED else known_value)
        macros[name.strip()] = value


@dataclass
class _Options:
    """nsplug's command line."""
    infile: str | None = None
    outfile: str | None = None
    force: bool = False
    lenient: bool = False
    strict: bool = False
    terminal: bool = False
    xfile: bool = False
    paths: list[str] = field(default_factory=lambda: ["."])
    tag: str | None = None
    macros: dict[str, str] = field(default_factory=dict)


def _parse_args(argv: list[str]) -> _Options | int:
    """The options, or the exit status when there is nothing to expand (help, version, a bad
    command line). A macro file that cannot be read is a ConfigError."""
    o = _Options()
    flags = {"-f": "force", "--force": "force", "-x": "xfile", "--xfile": "xfile", "-s": "strict",
             "--strict": "strict", "-l": "lenient", "--lenient": "lenient", "-t": "terminal",
             "--terminal": "terminal"}
    i = 0
    while i < len(argv):
        arg = argv[i]
        position = i + 1  # nsplug's argv index
        if arg in ("-h", "--help", "-help"):
            print(__doc__)
            return 0
        if arg in ("-v", "--version", "-version"):
            from auvplume import __version__

            print(f"auvplume nsplug {__version__}")
            return 0
        if arg in flags:
            setattr(o, flags[arg], True)
        elif arg.startswith("--path="):
            o.paths += [p.strip() for p in arg[len("--path="):].split(":") if p.strip()]
        elif arg.startswith("--tag="):
            o.tag = arg[len("--tag="):]
        elif arg in ("-p", "--path") and i + 1 < len(argv):
            i += 1
            o.paths += [p.strip() for p in argv[i].split(":") if p.strip()]
        elif arg in ("-i", "--interactive", "-I", "--impatient"):
            _say(f"{arg} is not supported: undefined macros are reported, not prompted for")
            return 1
        elif arg.startswith("--macros="):
            _read_macro_file(arg[len("--macros="):], o.macros)
        elif position == 1:
            o.infile = arg
        elif position == 2:
            o.outfile = arg
        elif "=" in arg:
            name, _, value = arg.partition("=")
            o.macros[name] = value
        else:
            o.macros[arg] = DEFINED
        i += 1
    for name, given in (("an input", o.infile), ("an output", o.outfile)):
        if given is None:
            _say(f"aborted: {name} file must be provided")
            return 1
    return o


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        o = _parse_args(argv)
        if isinstance(o, int):
            return o
        source = Path(o.infile)
        if o.xfile and Path(o.infile + "x").is_file():
            source = Path(o.infile + "x")
        if not source.is_file():
            _say(f"aborted: {o.infile} cannot be opened")
            return 1
        lines, warnings = expand_lines(source, o.macros, lenient=o.lenient, search_path=o.paths,
                                       strict=o.strict, tag=o.tag)
    except ConfigError as error:
        _say(f"error: {error}")
        _say("aborting without writing the new file")
        return 1
    for warning in warnings:
        _say(f"warning: {warning}")
    text = "".join(line.text + "\n" for line in lines)
    if o.terminal:
        sys.stdout.write(text)
        return 0
    target = Path(o.outfile)
    if target.exists() and not o.force and not _may_replace(target):
        _say(f"aborted: the file {target} will not be created (it exists; -f overwrites)")
        return 1
    try:
        target.write_text(text, encoding="utf-8", errors="surrogateescape")
    except OSError as exc:
        _say(f"aborted: the file [{target}] cannot be written to: {exc.strerror}")
        return 1
    return 0


def _may_replace(target: Path) -> bool:
    """nsplug's "Replace? (y/N)" prompt, asked only on a terminal."""
    if not sys.stdin.isatty():
        return False
    answer = input(f"Warning: File {target} already exists. Replace? (y/N) ")
    return answer.strip().lower() == "y"


if __name__ == "__main__":
    raise SystemExit(main())
