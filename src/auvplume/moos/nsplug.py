"""`auvplume nsplug`: MOOS-IvP's nsplug command line over auvplume's expander.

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

import sys
from dataclasses import dataclass, field
from pathlib import Path

from auvplume.moos.mission import DEFINED, ConfigError, expand_lines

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
