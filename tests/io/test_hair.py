"""The .hair format: write → read round trips, and a reader that refuses every corrupt file clearly."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from potentia.io.hair import HEADER_SIZE, HairFileError, read_hair, write_hair

rng = np.random.default_rng(5)


def _strands(counts):
    return [np.cumsum(rng.normal(size=(c, 3)), axis=0) for c in counts]


def _same_strands(model, strands):
    got = model.strands()
    assert len(got) == len(strands)
    for a, b in zip(got, strands, strict=True):
        assert a.shape == b.shape
        np.testing.assert_array_equal(a, b.astype(np.float32))  # stored as float32: exact after rounding


def test_round_trip_of_strands_with_different_lengths(tmp_path):
    strands = _strands([3, 17, 1, 9])
    n = sum(len(s) for s in strands)
    thickness, colors = rng.uniform(0.1, 1, n), rng.uniform(0, 1, (n, 3))
    write_hair(tmp_path / "a.hair", strands, thickness=thickness, colors=colors, info="potentia test")
    model = read_hair(tmp_path / "a.hair")
    _same_strands(model, strands)
    np.testing.assert_array_equal(model.segments, [2, 16, 0, 8])
    np.testing.assert_array_equal(model.thickness, thickness.astype(np.float32))
    np.testing.assert_array_equal(model.colors, colors.astype(np.float32))
    assert model.transparency is None and model.info == "potentia test"


def test_equal_strands_are_written_without_a_segments_array(tmp_path):
    strands = _strands([5, 5, 5])
    path = write_hair(tmp_path / "b.hair", strands, default_thickness=0.25)
    header = struct.unpack("<4sIIII", path.read_bytes()[:20])
    assert header == (b"HAIR", 3, 15, 2, 4)  # flags: points only; default segments 4
    assert path.stat().st_size == HEADER_SIZE + 15 * 12
    model = read_hair(path)
    _same_strands(model, strands)
    assert model.default_thickness == 0.25


def test_a_model_writes_back_unchanged(tmp_path):
    write_hair(tmp_path / "c.hair", _strands([4, 2]), transparency=[0.5] * 6)
    first = (tmp_path / "c.hair").read_bytes()
    write_hair(tmp_path / "d.hair", read_hair(tmp_path / "c.hair"))
    assert (tmp_path / "d.hair").read_bytes() == first


def test_writer_refuses_what_the_format_cannot_hold(tmp_path):
    with pytest.raises(ValueError, match="strand 1 must have shape"):
        write_hair(tmp_path / "e.hair", [np.zeros((2, 3)), np.zeros((2, 2))])
    with pytest.raises(ValueError, match="info is 89 bytes"):
        write_hair(tmp_path / "e.hair", _strands([2]), info="x" * 89)
    with pytest.raises(ValueError, match="thickness must have shape"):
        write_hair(tmp_path / "e.hair", _strands([2]), thickness=[1.0])
    assert not list(tmp_path.iterdir())  # nothing written, no temporary left behind


@pytest.fixture
def good(tmp_path):
    strands = _strands([4, 7, 2])
    n = sum(map(len, strands))
    return write_hair(tmp_path / "good.hair", strands, thickness=np.ones(n), colors=np.ones((n, 3))).read_bytes()


def _read(tmp_path, data: bytes):
    path = tmp_path / "bad.hair"
    path.write_bytes(data)
    return read_hair(path)


def _patched(data: bytes, offset: int, fmt: str, value) -> bytes:
    out = bytearray(data)
    struct.pack_into(fmt, out, offset, value)
    return bytes(out)


def test_truncated_files_are_refused_at_every_length(tmp_path, good):
    for length in [0, 3, 4, 50, HEADER_SIZE - 1, *range(HEADER_SIZE, len(good), 7), len(good) - 1]:
        with pytest.raises(HairFileError) as err:
            _read(tmp_path, good[:length])
        assert "bad.hair: not a valid .hair file" in str(err.value)
        assert "truncated" in str(err.value) or "shorter than the 128-byte header" in str(err.value)


@pytest.mark.parametrize(
    ("offset", "fmt", "value", "message"),
    [
        (0, "<4s", b"HAIX", "starts with b'HAIX', not b'HAIR'"),
        (4, "<I", 2**32 - 1, "need .* bytes but the file has"),  # strand count far beyond the file
        (8, "<I", 2**31, "need .* bytes but the file has"),  # point count far beyond the file
        (8, "<I", 12, "bytes follow the arrays"),  # fewer points than stored
        (12, "<I", 0x3F, r"unknown bits 0x20"),
        (12, "<I", 1 | 4 | 16, "no points array"),
    ],
)
def test_inconsistent_headers_are_refused(tmp_path, good, offset, fmt, value, message):
    with pytest.raises(HairFileError, match=message):
        _read(tmp_path, _patched(good, offset, fmt, value))


def test_segments_that_disagree_with_the_point_count_are_refused(tmp_path, good):
    with pytest.raises(HairFileError, match="segments array gives 14 points but the header says 13"):
        _read(tmp_path, _patched(good, HEADER_SIZE, "<H", 4))  # first strand: 3 → 4 segments


def test_non_finite_points_are_refused(tmp_path, good):
    with pytest.raises(HairFileError, match="point 1 is not finite"):
        _read(tmp_path, _patched(good, HEADER_SIZE + 6 + 12 + 4, "<f", float("nan")))


def test_random_corruption_gives_a_model_or_a_clear_error(tmp_path, good):
    """Flip random bytes (header and body): the reader returns or raises HairFileError, nothing else."""
    for _ in range(300):
        data = bytearray(good)
        for i in rng.integers(0, 40 if rng.random() < 0.7 else len(data), rng.integers(1, 4)):
            data[i] = rng.integers(0, 256)
        try:
            model = _read(tmp_path, bytes(data))
        except HairFileError:
            continue
        assert len(model.points) == model.segments.sum() + model.n_strands


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(HairFileError, match="cannot be read"):
        read_hair(tmp_path / "none.hair")
