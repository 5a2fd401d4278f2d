"""Fuzzed scene files through ``potentia run`` and ``potentia check``: the command-line contract holds.

Every case must end with exit code 0, 1 or 2, with exactly one line on stderr for 1 and 2, no
traceback, no signal, no hang, and nothing written outside --out (``check`` writes nothing).
"""

from __future__ import annotations

from fuzz_inputs import (
    FULL_DISK,
    INTEGRATORS,
    TABLES,
    Fuzz,
    Tally,
    builtin_doc,
    dumps,
    fuzz_settings,
    keys,
    mutate,
    small,
    term,
    text,
    values,
)
from fuzz_runner import Case, run_cases
from hypothesis import given
from hypothesis import strategies as st

BUILTINS = ["rope", "cloth", "hair", "oscillator", "orbit"]
#: Command-line options beside the scene, some of them wrong.
OPTIONS = [
    ["--dt", "0"], ["--dt", "-1"], ["--dt", "nan"], ["--dt", "inf"], ["--dt", "1e-300"], ["--dt", "1e308"],
    ["--integrator", "explicit_euler"], ["--integrator", "rk4"], ["--integrator", "verlet"],
    ["--record-every", "0"], ["--record-every", "-1"], ["--record-every", "2"], ["--record-every", str(2**63 - 1)],
    ["--seed", "-1"], ["--seed", str(2**64)], ["--seed", str(2**63 - 1)], ["--seed", "7"],
    ["--pause-at", "-1"], ["--pause-at", "0"], ["--pause-at", "2"], ["--pause-at", str(2**63)],
]  # fmt: skip
#: Instead of --steps 3 (with --dt, so that the step count stays small).
DURATIONS = [["--duration", "0.02", "--dt", "0.01"], ["--duration", "0", "--dt", "0.01"],
             ["--duration", "-1", "--dt", "0.01"], ["--duration", "nan", "--dt", "0.01"],
             ["--duration", "inf", "--dt", "0.01"], ["--duration", "1e308", "--dt", "0.01"],
             ["--duration", "1e-300", "--dt", "0.01"]]  # fmt: skip
CHECK_SEEDS = [["--seed", "-1"], ["--seed", "3"], ["--seed", str(2**64)], ["--seed", str(2**63 - 1)]]

mutated_tally = Tally("test_mutated_builtin_scenes")
random_tally = Tally("test_random_scenes")
bytes_tally = Tally("test_corrupted_scene_text")


def scene_cases(fz: Fuzz, scene: str | bytes, note: str) -> list[Case]:
    """``potentia run`` (3 steps) and ``potentia check`` of one scene file, run side by side."""
    files = {"scene.toml": scene}
    length = fz.pick(DURATIONS) if fz.chance(0.2) else ["--steps", "3"]
    options = fz.pick(OPTIONS) if fz.chance(0.3) else []
    if "--dt" in options and "--dt" in length:
        options = []
    preview = fz.chance(0.07)  # previews take seconds: now and then
    full_disk = fz.pick(FULL_DISK) if fz.chance(0.1) else None
    run = ["run", "scene.toml", "--out", "out", "--quiet", *length, *options, *([] if preview else ["--no-preview"])]
    check = ["check", "scene.toml", *(fz.pick(CHECK_SEEDS) if fz.chance(0.2) else [])]
    return [
        Case(run, files, outputs=("out",), timeout=60.0 if preview else 30.0, file_size_limit=full_disk, note=note),
        Case(check, files, outputs=(), timeout=30.0, note=note),
    ]


@fuzz_settings(examples=14)
@given(st.data())
def _mutated(data):
    fz = Fuzz(data)
    name = fz.pick(BUILTINS)
    doc = builtin_doc(name)
    if fz.chance(0.8):
        small(doc)  # the built-in sizes, or small ones (fast), before mutating
    done = mutate(fz, doc, fz.pick([1, 1, 1, 2, 3]))
    mutated_tally.add(run_cases(scene_cases(fz, dumps(doc), f"built-in {name}: " + "; ".join(done))))


def test_mutated_builtin_scenes():
    _mutated()
    mutated_tally.check()


#: Tables of random keys and values, with the format's own table names and keys in the mix.
random_docs = st.dictionaries(
    st.one_of(st.sampled_from(TABLES), text),
    st.one_of(st.dictionaries(keys, values, max_size=5), values),
    min_size=1,
    max_size=4,
)


@fuzz_settings(examples=6)
@given(st.data())
def _random(data):
    fz = Fuzz(data)
    doc = fz.draw(random_docs, label="doc")
    source = fz.pick(["rope", "cloth", "hair", "particles", "orbit", None])
    if source and fz.chance(0.6):
        # a valid source of particles, so that the random tables reach the build and the run
        base = small(builtin_doc({"particles": "oscillator"}.get(source, source)))
        base.update({k: v for k, v in doc.items() if k not in ("rope", "cloth", "hair", "particles", "orbit")})
        doc = base
    if fz.chance(0.5):
        doc["terms"] = [term(fz) for _ in range(fz.int(1, 3))]
    if isinstance(doc.get("simulation"), dict):
        doc["simulation"]["integrator"] = fz.pick([*INTEGRATORS, "leapfrog"])
    random_tally.add(run_cases(scene_cases(fz, dumps(doc), "random tables")))


def test_random_scenes():
    _random()
    random_tally.check()


@fuzz_settings(examples=3)
@given(st.data())
def _corrupted(data):
    from potentia.scenes import builtin_text

    fz = Fuzz(data)
    raw = bytearray(builtin_text(fz.pick(BUILTINS)).encode())
    edits = []
    for _ in range(fz.int(1, 6)):
        i = fz.int(0, len(raw) - 1)
        b = fz.pick([0x00, 0xFF, 0xC3, 0x80, ord("["), ord("="), ord('"'), ord("\n"), ord("9")])
        raw[i] = b
        edits.append(f"byte {i} = {b:#04x}")
    if fz.chance(0.3):
        cut = fz.int(0, len(raw))
        raw = raw[:cut]
        edits.append(f"cut at {cut}")
    bytes_tally.add(run_cases(scene_cases(fz, bytes(raw), "; ".join(edits))))


def test_corrupted_scene_text():
    _corrupted()
    bytes_tally.check()
