"""nsplug: MOOS-IvP's own test cases give their targets through preprocess() and `auvplume nsplug`;
includes, newlines and the command line behave as the real nsplug's (compared with it when a
build is on PATH or in AUVPLUME_MOOS_BIN); bad text is a ConfigError, never a hang."""
from __future__ import annotations

import re
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auvplume.moos import nsplug
from auvplume.moos.mission import ConfigError, MissionFile, preprocess
from auvplume.testing import moos_ivp_program

CASES2 = "data/moos-examples/nsplug-testcases/testcases2"
CASES = "data/moos-examples/nsplug-testcases/testcases"


def real_nsplug() -> str | None:
    return moos_ivp_program("nsplug")


def split_case_file(path: Path) -> dict[str, list[str]]:
    """The blocks of a testcases2 file: name -> lines (separators and File: lines removed)."""
    blocks: dict[str, list[str]] = {}
    current = None
    for line in path.read_text().splitlines():
        if line.startswith("//====") or line.startswith("//----"):
            current = None
        elif line.startswith("File: "):
            current = line[len("File: "):].strip()
            blocks[current] = []
        elif current is not None:
            blocks[current].append(line)
    return blocks


def normalised(lines) -> list[str]:
    """What `diff -B -b` compares: blank lines dropped, runs of blanks collapsed, ends trimmed."""
    return [" ".join(line.split()) for line in lines if line.strip()]


def collect(shared: Path):
    for case_file in sorted((shared / CASES2).glob("test_*.txt")):
        blocks = split_case_file(case_file)
        for name, lines in blocks.items():
            if "_beg" in name:
                yield case_file.name, name, lines, blocks[name.replace("_beg", "_tar")], blocks


def write_case(work: Path, name: str, beg: list[str], blocks) -> list[str]:
    """The case's files in ``work``; returns its nsplug arguments (the Args: line)."""
    work.mkdir()
    for other, lines in blocks.items():  # plain blocks (no _beg/_tar) are files the cases include
        if "_beg" not in other and "_tar" not in other:
            (work / other).write_text("\n".join(lines) + "\n")
    (work / name).write_text("\n".join(beg[1:]) + "\n")
    assert beg[0].startswith("Args:")
    return beg[0][len("Args:"):].split()


def parse_args(args: list[str]):
    defines, lenient = {}, False
    for word in args:
        if word in ("--lenient", "-l"):
            lenient = True
        elif "=" in word:
            name, _, value = word.partition("=")
            defines[name] = value
        else:
            defines[word] = ""
    return defines, lenient


def test_every_testcases2_case_gives_its_target(shared_dir, tmp_path):
    cases = list(collect(shared_dir))
    assert len(cases) >= 14, "the testcases2 README lists 14 cases"
    failures = []
    for file_name, name, beg, target, blocks in cases:
        work = tmp_path / name.replace(".txt", "")
        defines, lenient = parse_args(write_case(work, name, beg, blocks))
        result = preprocess(work / name, defines, lenient=lenient)
        if normalised(result.splitlines()) != normalised(target):
            failures.append(f"{file_name}/{name}: got {normalised(result.splitlines())}, want {normalised(target)}")
    assert not failures, "\n".join(failures)


def test_every_testcases2_case_through_the_command_line(shared_dir, tmp_path, monkeypatch):
    """`auvplume nsplug beg res -f ARGS` as the cases' verify.sh runs nsplug, in the case's folder."""
    failures = []
    for file_name, name, beg, target, blocks in collect(shared_dir):
        work = tmp_path / name.replace(".txt", "")
        args = write_case(work, name, beg, blocks)
        monkeypatch.chdir(work)
        result = name.replace("_beg", "_res")
        assert nsplug.main([name, result, "-f", *args]) == 0, f"{file_name}/{name}"
        if normalised((work / result).read_text().splitlines()) != normalised(target):
            failures.append(f"{file_name}/{name}")
    assert not failures


@pytest.mark.parametrize("case", ["test_ifdef.txt", "test_nested.txt"])
def test_self_checking_cases_pass(shared_file, case):
    """These files print PASS or FAIL lines depending on how the conditions evaluate."""
    source = shared_file(f"{CASES}/{case}")
    out = preprocess(source, {})
    results = [line for line in out.splitlines() if "Test #" in line]
    assert results
    assert not [line for line in results if "FAIL" in line], out
    expected_tests = set(re.findall(r"Test #(\d+)", source.read_text()))
    assert set(re.findall(r"Test #(\d+)", out)) == expected_tests


def test_meta_files_with_include_and_redefinition(shared_file):
    source = shared_file(f"{CASES}/meta_test.bhv")
    out = preprocess(source, {"FOO": "7"}).splitlines()
    assert "BAR is $(BAR) HELLO=$(WORLD)" in out  # a line with an undefined macro stays unexpanded
    assert "BAR is 22 HELLO=$(WORLD)" in preprocess(source, {}, lenient=True).splitlines()
    assert "BAR is 33" in out                    # later #define overwrites
    assert "FOO is 7" in out
    assert out[-2:] == ["Done", ""]              # the file's final newline leaves an empty line
    assert any("BEGIN FILE: meta_test_inc.bhv" in line for line in out)


def test_meta_vehicle_elseifdef_and_dollar_define(shared_file, tmp_path):
    source = shared_file(f"{CASES}/meta_vehicle.bhv")
    # Its trailing notes have a bare "#elseifdef" line, which nsplug rejects too.
    with pytest.raises(ConfigError, match=r"meta_vehicle\.bhv:61: dangling #elseifdef"):
        preprocess(source, {})
    head = tmp_path / "head.bhv"
    head.write_text("\n".join(source.read_text().splitlines()[:50]) + "\n")
    out = preprocess(head, {"FOO": "123", "BAR": "Hello"}).splitlines()
    assert "gotcha later" in out and "gotcha now" not in out and "gotcha sooner" not in out
    assert "woops" in out
    assert "World" in out                  # "#define $(BAR) World" redefines BAR
    assert "Time for dessert!!!!" in out
    assert "Its a girl my Lord" in out
    assert "In a flatbed Ford" not in out  # TWO is undefined (TWOO was defined)


def test_upper_case_and_defaults(tmp_path):
    src = tmp_path / "t.moos"
    src.write_text("name = %(VNAME) $(VNAME) %(X:=henry) $(Y=abc)")  # no final newline: no empty line
    assert preprocess(src, {"VNAME": "abe"}) == "name = ABE abe HENRY abc\n"


def test_each_file_ends_as_nsplug_reads_it(tmp_path):
    """nsplug splits a file at each newline, so one ending with a newline adds an empty line,
    an included one too; a file whose lines are all skipped gives nothing."""
    (tmp_path / "plug.moos").write_text("P = 1\n")
    top = tmp_path / "top.moos"
    top.write_text("A = 1\n#include plug.moos\nB = 2\n")
    assert preprocess(top) == "A = 1\nP = 1\n\nB = 2\n\n"
    skipped = tmp_path / "skipped.moos"
    skipped.write_text("#ifdef NOPE\nx\n#endif")
    assert preprocess(skipped) == ""


def test_includes_resolve_against_the_search_path_not_the_including_file(tmp_path, monkeypatch):
    """nsplug's m_path: "." (here the top file's folder) then --path, for every #include."""
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "plugs.moos").write_text("<tag><one>\nA = $(V)\n#define SKIPPED\n<tag><two>\nB = 2")
    (tmp_path / "sub" / "inner.moos").write_text("#include sub/plugs.moos <two>\nC = 3")
    top = tmp_path / "top.moos"
    top.write_text('#include "sub/plugs.moos" <one>\n#include sub/inner.moos')
    monkeypatch.chdir("/")
    assert preprocess(top, {"V": "x"}) == "A = x\nB = 2\nC = 3\n"
    (tmp_path / "sub" / "inner.moos").write_text("#include plugs.moos <two>\n")  # next to inner: not found
    with pytest.raises(ConfigError, match=r"inner\.moos:1.*'plugs\.moos' not found"):
        preprocess(top, {"V": "x"})
    assert preprocess(top, {"V": "x"}, include_path=[tmp_path / "sub"]) == "A = x\nB = 2\n\n"


def test_errors_name_file_and_line(tmp_path):
    a = tmp_path / "a.moos"
    a.write_text("x = 1\n#include missing.moos\n")
    with pytest.raises(ConfigError, match=r"a\.moos:2.*missing\.moos"):
        preprocess(a, {})
    loop = tmp_path / "loop.moos"
    loop.write_text("#include loop.moos\n")
    with pytest.raises(ConfigError, match="loop"):
        preprocess(loop, {})
    dangling = tmp_path / "d.moos"
    dangling.write_text("x\n#endif\n")
    with pytest.raises(ConfigError, match=r"d\.moos:2"):
        preprocess(dangling, {})


def test_define_in_skipped_region_is_ignored(tmp_path):
    src = tmp_path / "s.moos"
    src.write_text("#ifdef NOPE\n#define A 1\n#endif\n#ifndef A\nno A\n#endif")
    assert preprocess(src, {}) == "no A\n"


# -- a macro that refers to itself (issue 14 item 6) -----------------------------------------

SELF_REFERENCES = [
    ("#define X $(X)$(X)\nA = $(X)\n", "X", 2),           # doubles on each of 100 passes
    ("#define X $(Y)\n#define Y a$(X)\n\nB = $(X)\n", "X", 4),  # through another macro
    ("#define X %(X)\nA = %(X)\n", "X", 2),
]


@pytest.mark.parametrize("text, macro, line", SELF_REFERENCES)
@pytest.mark.slow
def test_a_self_referring_macro_is_an_error_naming_it_and_the_line(tmp_path, text, macro, line):
    src = tmp_path / "self.moos"
    src.write_text(text)
    # in a child with 1 GB of address space: before the fix this ran out of memory or forever
    code = ("import resource, sys\nresource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))\n"
            "from auvplume.moos.mission import ConfigError, preprocess\n"
            "try:\n    preprocess(sys.argv[1])\nexcept ConfigError as e:\n    print(e)\n")
    result = subprocess.run([sys.executable, "-c", code, str(src)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr[-2000:]
    assert re.search(rf"self\.moos:{line}: macro {macro} refers to itself", result.stdout), result.stdout


def test_a_line_growing_without_a_cycle_is_stopped(tmp_path):
    levels = "".join(f"#define M{i} $(M{i + 1})$(M{i + 1})\n" for i in range(40))
    src = tmp_path / "grow.moos"
    src.write_text(levels + "#define M40 x\nA = $(M0)\n")
    with pytest.raises(ConfigError, match=r"grow\.moos:42: expanding"):
        preprocess(src)


def test_an_unreferenced_self_reference_is_harmless(tmp_path):
    src = tmp_path / "ok.moos"
    src.write_text("#define X $(X)$(X)\nA = 1\n")
    assert preprocess(src) == "A = 1\n\n"


# -- the command line --------------------------------------------------------------------------

def run_cli(*args, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "auvplume", "nsplug", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)


@pytest.mark.slow
def test_command_line_macros_force_and_refusal(tmp_path):
    (tmp_path / "in.moos").write_text("Community = $(VNAME)\nPort = $(PORT=9000)\n#ifdef SIM\nsim\n#endif\n")
    result = run_cli("in.moos", "out.moos", "-f", "VNAME=abe", "SIM", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "out.moos").read_text() == "Community = abe\nPort = 9000\nsim\n\n"
    # an existing output is kept without -f (no terminal to ask on)
    result = run_cli("in.moos", "out.moos", "VNAME=bob", cwd=tmp_path)
    assert result.returncode == 1 and "will not be created" in result.stderr
    assert "abe" in (tmp_path / "out.moos").read_text()
    # -t prints instead of writing; a missing output argument is refused like nsplug does
    assert run_cli("in.moos", "x.moos", "-t", "VNAME=t", cwd=tmp_path).stdout.startswith("Community = t\n")
    assert not (tmp_path / "x.moos").exists()
    assert run_cli("in.moos", cwd=tmp_path).returncode == 1


@pytest.mark.slow
def test_command_line_path_strict_lenient_and_tag(tmp_path):
    (tmp_path / "plugs").mkdir()
    (tmp_path / "plugs" / "p.moos").write_text("<tag><a>\nA = $(V)\n<tag><b>\nB = $(V) $(W)")
    (tmp_path / "in.moos").write_text("#include p.moos <b>\n")
    assert run_cli("in.moos", "o.moos", "-f", "V=1", cwd=tmp_path).returncode == 1  # not in "."
    assert run_cli("in.moos", "o.moos", "-f", "--path=plugs", "V=1", cwd=tmp_path).returncode == 0
    assert (tmp_path / "o.moos").read_text() == "B = $(V) $(W)\n\n"           # W undefined: line kept
    assert run_cli("in.moos", "o.moos", "-f", "-p", "plugs", "-l", "V=1", cwd=tmp_path).returncode == 0
    assert (tmp_path / "o.moos").read_text() == "B = 1 $(W)\n\n"
    result = run_cli("in.moos", "o.moos", "-f", "-p", "plugs", "-s", "V=1", cwd=tmp_path)
    assert result.returncode == 1 and "undefined macro" in result.stderr
    result = run_cli("plugs/p.moos", "o.moos", "-f", "--tag=a", "V=2", cwd=tmp_path)
    assert result.returncode == 0 and (tmp_path / "o.moos").read_text() == "A = 2\n"
    result = run_cli("self.moos", "o.moos", "-f", cwd=tmp_path)
    assert result.returncode == 1 and "cannot be opened" in result.stderr
    (tmp_path / "self.moos").write_text("#define X $(X)$(X)\nA = $(X)\n")
    result = run_cli("self.moos", "o.moos", "-f", cwd=tmp_path)
    assert result.returncode == 1 and "self.moos:2: macro X refers to itself" in result.stderr


REAL_CASES = {
    "include.moos": ("A = 1\n#include sub/plug.moos\nB = $(V)\n", ["V=2"]),
    "tagged.moos": ("#include sub/plug.moos <t>\nlast", []),
    "undefined.moos": ("A = $(NOPE)\nB = $(V) $(NOPE)\n// $(NOPE)\n", ["V=3", "-l"]),
    "bare.moos": ("#ifdef SIM\nsim\n#else\nreal\n#endif\n%(NAME) $(NAME=x)\n", ["SIM", "NAME=abe"]),
}


@pytest.mark.slow
@pytest.mark.skipif(real_nsplug() is None, reason="MOOS-IvP's nsplug is not on PATH or in AUVPLUME_MOOS_BIN")
def test_same_bytes_as_the_real_nsplug(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "plug.moos").write_text("P = $(V=0)\n<tag><t>\nT = 1\n#define IGNORED\n")
    for name, (text, args) in REAL_CASES.items():
        (tmp_path / name).write_text(text)
        subprocess.run([real_nsplug(), name, "real_" + name, "-f", *args], cwd=tmp_path,
                       capture_output=True, check=True, timeout=30)
        assert run_cli(name, "ours_" + name, "-f", *args, cwd=tmp_path).returncode == 0
        assert (tmp_path / ("ours_" + name)).read_bytes() == (tmp_path / ("real_" + name)).read_bytes(), name


# -- fuzz: any text is an expansion or a ConfigError, in bounded time and memory ---------------

DIRECTIVES = ["#define X $(X)$(X)", "#define Y $(X)", "#define X 1", "#define $(Y) v", "#ifdef X",
              "#ifdef X || Y", "#ifdef X && Y 1", "#ifndef Y", "#elseifdef Y", "#else", "#endif",
              "#include plug.moos", "#include plug.moos <t>", "#include self.moos", "#include nope",
              "<tag><t>", "A = $(X) %(Y) $(Z=1) $(W:=2)", "$(", "%(X", "ProcessConfig = p", "{", "}",
              "#define", "#include", "x\r", "\t#define  Z  $(Z)"]
fuzz_line = st.one_of(st.sampled_from(DIRECTIVES), st.text(st.characters(codec="utf-8"), max_size=40))


@settings(max_examples=150, deadline=2000, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(lines=st.lists(fuzz_line, max_size=30), defines=st.dictionaries(
    st.sampled_from(["X", "Y", "Z", "SIM"]), st.sampled_from(["", "1", "$(X)", "$(Y)$(Y)"]), max_size=3))
def test_fuzz_nsplug_text_is_expanded_or_a_config_error(tmp_path_factory, lines, defines):
    work = tmp_path_factory.mktemp("fuzz")
    (work / "plug.moos").write_text("P = $(X)\n<tag><t>\nT = %(Y)\n")
    source = work / "self.moos"
    source.write_text("\n".join(lines), encoding="utf-8", errors="surrogateescape")
    tracemalloc.start()
    try:
        text = preprocess(source, defines)
        MissionFile.from_text(text)
    except ConfigError:
        pass
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert peak < 64 << 20
