"""``.. potentia-benchmarks::`` writes the machine and every case of benchmarks/results.json."""

from __future__ import annotations

import json

import pytest
from potentia_sphinx import benchmarks
from rst import parse


def data():
    return json.loads(benchmarks.RESULTS.read_text())


def test_every_case_is_written_with_its_figures():
    d = data()
    text = "\n".join(benchmarks.benchmarks_rst())
    for name in d["results"]:
        assert f"\n{name}\n" in f"\n{text}"
    cloth = d["results"]["cloth-100"]
    assert benchmarks.num(cloth["potentia_steps_per_s"]) in text
    assert benchmarks.num(cloth["potentia_steps_per_s"] / cloth["numba_serial_steps_per_s"]) in text
    hair = d["results"]["hair-100k"]
    assert f"{benchmarks.num(hair['speedup'], 2)}× faster" in text
    for row in d["results"]["strand-scaling"]["rows"]["strands"]:
        assert f"{row['particles']:,}" in text


def test_the_machine_is_stated():
    m = data()["meta"]
    line = "\n".join(benchmarks.benchmarks_rst(["machine"]))
    assert f"{m['cpus']} CPUs" in line and m["python"] in line and m["date"] in line


def test_a_case_without_a_table_is_listed_value_by_value(tmp_path):
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"meta": data()["meta"], "results": {"new-case": {"steps_per_s": 123.456,
                                                                                 "rows": [{"n": 7}]}}}))  # fmt: skip
    text = "\n".join(benchmarks.benchmarks_rst(path=path))
    assert "``steps_per_s``" in text and "123" in text and "``rows.0.n``" in text


def test_numbers_are_rounded_to_three_digits():
    assert [benchmarks.num(v) for v in (2407.8, 97.29, 0.31277, 16.44)] == ["2,408", "97.3", "0.313", "16.4"]


def test_the_text_is_valid_restructuredtext():
    parse(benchmarks.benchmarks_rst())


def test_an_unknown_case_is_refused_naming_it():
    with pytest.raises(ValueError, match="no case 'cloth-7'"):
        benchmarks.benchmarks_rst(["cloth-7"])
