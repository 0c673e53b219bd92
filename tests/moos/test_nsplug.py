"""nsplug conformance: MOOS-IvP's own test cases give their targets through preprocess()."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from auvplume.moos.mission import ConfigError, preprocess

CASES2 = "data/moos-examples/nsplug-testcases/testcases2"
CASES = "data/moos-examples/nsplug-testcases/testcases"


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


def parse_args(line: str):
    assert line.startswith("Args:")
    defines, lenient = {}, False
    for word in line[len("Args:"):].split():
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
        work.mkdir()
        # Plain blocks (no _beg/_tar) are files the cases include.
        for other, lines in blocks.items():
            if "_beg" not in other and "_tar" not in other:
                (work / other).write_text("\n".join(lines) + "\n")
        defines, lenient = parse_args(beg[0])
        source = work / name
        source.write_text("\n".join(beg[1:]) + "\n")
        result = preprocess(source, defines, lenient=lenient)
        if normalised(result.splitlines()) != normalised(target):
            failures.append(f"{file_name}/{name}: got {normalised(result.splitlines())}, want {normalised(target)}")
    assert not failures, "\n".join(failures)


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
    assert out[-1] == "Done"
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
    src.write_text("name = %(VNAME) $(VNAME) %(X:=henry) $(Y=abc)\n")
    assert preprocess(src, {"VNAME": "abe"}) == "name = ABE abe HENRY abc\n"


def test_include_relative_to_including_file_and_tags(tmp_path, monkeypatch):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "plugs.moos").write_text(
        "<tag><one>\nA = $(V)\n<tag><two>\nB = 2\n"
    )
    (tmp_path / "sub" / "inner.moos").write_text("#include plugs.moos <two>\nC = 3\n")
    top = tmp_path / "top.moos"
    top.write_text('#include "sub/plugs.moos" <one>\n#include sub/inner.moos\n')
    monkeypatch.chdir("/")
    assert preprocess(top, {"V": "x"}) == "A = x\nB = 2\nC = 3\n"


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
    src.write_text("#ifdef NOPE\n#define A 1\n#endif\n#ifndef A\nno A\n#endif\n")
    assert preprocess(src, {}) == "no A\n"
