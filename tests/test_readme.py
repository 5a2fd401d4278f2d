"""The README's examples run as written, its links lead to pages that exist, and its figures are the benchmarks'."""

from __future__ import annotations

import json
import re
import shlex
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TEXT = README.read_text()
BLOCKS = re.findall(r"```python\n(.*?)```", TEXT, flags=re.S)
CONSOLE = re.findall(r"```console\n(.*?)```", TEXT, flags=re.S)


def test_readme_is_a_front_door():
    assert len(TEXT.splitlines()) <= 150
    assert len(BLOCKS) >= 1 and len(CONSOLE) >= 1
    assert len(BLOCKS[0].strip().splitlines()) <= 15
    assert len(CONSOLE[0].strip().splitlines()) <= 5


@pytest.mark.parametrize("code", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_example_runs(code, capsys):
    exec(compile(code, str(README), "exec"), {})
    out = capsys.readouterr().out
    assert "FAIL" not in out
    sag = float(re.search(r"sag after [\d.]+ s: ([\d.]+) m", out).group(1))
    energies = [float(e) for e in re.search(r"energy: (\S+) J -> (\S+) J", out).groups()]
    assert sag > 0 and energies[1] < energies[0]  # it hangs down, and the damping takes energy out


@pytest.mark.parametrize("block", CONSOLE, ids=[f"console{i}" for i in range(len(CONSOLE))])
def test_readme_commands_run(block, tmp_path, monkeypatch, capsys):
    """Each ``$ potentia ...`` line, in order, in a fresh folder; ``> FILE`` writes the output there."""
    from potentia.cli import main

    monkeypatch.chdir(tmp_path)
    for line in block.strip().splitlines():
        command = line.removeprefix("$ ").split("#")[0]
        words = shlex.split(command)
        target = None
        if ">" in words:
            words, target = words[: words.index(">")], words[words.index(">") + 1]
        assert words[0] == "potentia", line
        capsys.readouterr()
        assert main(words[1:]) == 0, line
        if target:
            (tmp_path / target).write_text(capsys.readouterr().out)
    assert (tmp_path / "out" / "rope.h5").is_file() and (tmp_path / "out" / "rope.pvd").is_file()


def test_readme_links_lead_to_pages():
    for link in re.findall(r"\]\(((?!https?:)[^)#]+)\)", TEXT):
        assert (ROOT / link).exists(), f"README links to {link}, which does not exist"
    for image in re.findall(r'src="([^"]+)"', TEXT):
        assert (ROOT / image).is_file(), image


def test_readme_figures_are_those_of_the_benchmarks():
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    from potentia_sphinx.benchmarks import num

    r = json.loads((ROOT / "benchmarks" / "results.json").read_text())["results"]
    hair, cloth = r["hair-100k"], r["cloth-100"]
    figures = {
        "one implicit Euler\n  step in": num(hair["strands"]["step_s"]),
        "µs per particle-step": num(hair["strands"]["us_per_particle_step"]),
        "KiB per particle": num(hair["strands"]["peak_kib_per_particle"]),
        "faster": num(hair["speedup"], 2) + "×",
        "exponent of": f"{r['strand-scaling']['fitted_exponent']['strands']:.2f}",
        "steps/s (": num(cloth["potentia_steps_per_s"]),
        "million springs/s": num(cloth["springs_per_s"] / 1e6),
        "serial Numba loop": num(cloth["ratio_vs_numba_serial"]) + "×",
        "Warp's CPU": num(cloth["ratio_vs_warp_cpu"]) + "×",
        "steps/s warm": num(r["hair-scene"]["strands"]["steps_per_s"]),
        "the general path.": num(r["hair-scene"]["speedup"], 2) + "×",
    }
    section = TEXT[TEXT.index("## Headline figures") : TEXT.index("## Documentation")]
    flat = " ".join(section.split())
    for context, figure in figures.items():
        context = " ".join(context.split())
        i = flat.index(context)
        assert figure in flat[max(0, i - 60) : i + len(context) + 60], f"{figure} not beside {context!r}"
