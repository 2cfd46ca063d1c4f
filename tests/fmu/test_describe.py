"""cosim.fmu.describe: the pure-data summary of a model description, and the one-line
errors for what is not a usable FMU."""

from __future__ import annotations

import math
import struct
import zipfile
import zlib
from pathlib import Path

import fmpy
import pytest

from cosim.errors import ConfigError, InputError
from cosim.fmu import describe, validate


def test_the_servo_description(fmus: dict[str, Path]) -> None:
    d = describe(fmus["servo"], require_cs=True)
    md = fmpy.read_model_description(str(fmus["servo"]))
    assert (d.fmi_version, d.fmi_major, d.model_name, d.guid) == ("2.0", 2, "servo", md.guid)
    assert [v.name for v in d.inputs] == ["u", "tau_load", "q", "qd"]
    assert [v.name for v in d.outputs] == ["tau", "theta", "omega", "current"]
    assert {v.name: v.unit for v in d.outputs} == {
        "tau": "N.m",
        "theta": "rad",
        "omega": "rad/s",
        "current": "A",
    }
    assert dict(d.dependencies) == {
        "tau": ("u", "q", "qd"),
        "theta": (),
        "omega": (),
        "current": ("u",),
    }
    limit = d.variable("current_limit")
    assert (limit.causality, limit.variability, limit.type) == ("parameter", "tunable", "Real")
    assert math.isinf(limit.start)
    mode = d.variable("mode")
    assert (mode.type, mode.start, mode.variability) == ("Integer", 0, "fixed")
    assert d.variable("gear_ratio").start == 101.0
    c = d.capabilities
    assert (c.co_simulation, c.model_exchange, c.model_identifier) == (True, False, "servo")
    assert c.can_interpolate_inputs
    assert c.can_get_and_set_fmu_state
    assert c.can_serialize_fmu_state
    assert c.max_output_derivative_order == 0
    assert "linux64" in d.platforms
    assert dict(d.default_experiment) == {"start": 0.0, "stop": 1.0, "step": 0.001}
    with pytest.raises(
        InputError, match=r"no variable 'gear_ration' \(did you mean 'gear_ratio'\?\)"
    ):
        d.variable("gear_ration")


def test_the_fmi3_servo_description(fmus: dict[str, Path]) -> None:
    d = describe(fmus["servo_fmi3"], require_cs=True)
    assert d.fmi_version == "3.0"
    assert d.variable("mode").type == "Int32"
    assert d.variable("time").causality == "independent"
    assert not d.capabilities.can_interpolate_inputs  # FMI 3.0 has no input derivatives
    assert dict(d.dependencies) == {
        "tau": ("u", "q", "qd"),
        "theta": (),
        "omega": (),
        "current": ("u",),
    }


def _rezip(src: Path, dst: Path, *, drop: str = "", stored: bool = False) -> Path:
    with (
        zipfile.ZipFile(src) as zin,
        zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED if stored else zipfile.ZIP_DEFLATED) as zout,
    ):
        for item in zin.infolist():
            if not (drop and item.filename.startswith(drop)):
                zout.writestr(item.filename, zin.read(item.filename))
    return dst


def test_errors_name_the_file_in_one_line(fmus: dict[str, Path], tmp_path: Path) -> None:
    missing = tmp_path / "missing.fmu"
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip at all")
    truncated = tmp_path / "truncated.fmu"
    truncated.write_bytes(fmus["servo"].read_bytes()[:2000])
    stored = _rezip(fmus["servo"], tmp_path / "stored.fmu", stored=True)
    data = bytearray(stored.read_bytes())
    with zipfile.ZipFile(stored) as zf:
        info = zf.getinfo("binaries/linux64/servo.so")
    at = info.header_offset + 30 + len(info.filename) + 100  # inside the stored binary
    data[at] ^= 0xFF
    corrupt = tmp_path / "corrupt.fmu"
    corrupt.write_bytes(bytes(data))
    no_xml = _rezip(fmus["servo"], tmp_path / "no_xml.fmu", drop="modelDescription.xml")
    no_binary = _rezip(fmus["servo"], tmp_path / "no_binary.fmu", drop="binaries/")
    cases = [
        (missing, {}, f"{missing}: no such file"),
        (tmp_path, {}, f"{tmp_path}: is a directory, not an .fmu archive"),
        (junk, {}, f"{junk}: not an FMU (not a zip archive)"),
        (truncated, {}, f"{truncated}: corrupt zip archive (truncated: no central directory)"),
        (
            corrupt,
            {},
            f"{corrupt}: corrupt zip archive (bad CRC-32 for 'binaries/linux64/servo.so')",
        ),
        (no_xml, {}, f"{no_xml}: no modelDescription.xml in the archive"),
        (
            no_binary,
            {"require_cs": True},
            f"{no_binary}: no binary for this platform (linux64: "
            "binaries/linux64/servo.so is missing); the FMU has: c-code",
        ),
        (
            fmus["me_only"],
            {"require_cs": True},
            f"{fmus['me_only']}: a Model Exchange FMU (no "
            "Co-Simulation interface): cosim co-simulates Co-Simulation FMUs",
        ),
    ]
    for path, kwargs, expected in cases:
        with pytest.raises(ConfigError) as err:
            describe(path, **kwargs)
        assert str(err.value) == expected
    assert describe(no_binary).platforms == ("c-code",)  # info still reads it
    assert describe(fmus["me_only"]).capabilities.model_exchange


def test_an_unreadable_model_description(tmp_path: Path) -> None:
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0'")
    with pytest.raises(ConfigError) as err:
        describe(bad)
    assert str(err.value).startswith(f"{bad}: modelDescription.xml: ")
    assert "\n" not in str(err.value)


def test_validate_reports_fmpys_problems(fmus: dict[str, Path], tmp_path: Path) -> None:
    assert validate(fmus["servo"]) == []
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(fmus["servo"]) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":  # theta loses its ModelStructure entry
                data = data.replace(b'<Unknown index="6" dependencies=""/>', b"")
            zout.writestr(item.filename, data)
    assert validate(broken) == [
        "ModelStructure/Outputs must have exactly one entry for each "
        'variable with causality="output".'
    ]
    text = tmp_path / "x.txt"
    text.write_text("x")
    with pytest.raises(ConfigError, match="not an FMU"):
        validate(text)


def test_an_archive_that_would_unpack_too_big_is_refused_before_inflating(
    fmus: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bomb = _rezip(fmus["servo"], tmp_path / "bomb.fmu")
    zeros = b"\0" * (1 << 24)  # 16 MiB of zeros deflate to ~16 kB: a ratio of ~1000
    with zipfile.ZipFile(bomb, "a", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        zf.writestr("resources/table.bin", zeros)
        info = zf.getinfo("resources/table.bin")
    assert bomb.stat().st_size < 1 << 20
    ratio = info.file_size / info.compress_size
    assert ratio > 100
    with pytest.raises(ConfigError) as err:
        describe(bomb)
    assert str(err.value) == (
        f"{bomb}: member 'resources/table.bin' would unpack {info.compress_size} bytes to "
        f"{1 << 24} (ratio {ratio:.0f} > 100, COSIM_FMU_MAX_RATIO): refused as a zip bomb"
    )
    monkeypatch.setenv("COSIM_FMU_MAX_RATIO", "2000")  # the limit is the user's to raise
    assert describe(bomb).model_name
    # the total: the plain servo FMU above a lowered limit
    with zipfile.ZipFile(fmus["servo"]) as zf:
        total = sum(i.file_size for i in zf.infolist())
    monkeypatch.setenv("COSIM_FMU_MAX_BYTES", str(total - 1))
    with pytest.raises(ConfigError) as err:
        describe(fmus["servo"])
    assert str(err.value) == (
        f"{fmus['servo']}: the archive would unpack to more than {total - 1} bytes "
        "(COSIM_FMU_MAX_BYTES): refused"
    )
    monkeypatch.setenv("COSIM_FMU_MAX_BYTES", "lots")
    with pytest.raises(ConfigError, match=r"^COSIM_FMU_MAX_BYTES: not a number: 'lots'$"):
        describe(fmus["servo"])


@pytest.mark.parametrize("vr", ["-1", "4294967296", "99999999999999999999"])
def test_a_value_reference_outside_uint32_is_one_line_naming_the_variable(
    fmus: dict[str, Path], tmp_path: Path, vr: str
) -> None:
    bad = tmp_path / "bad_vr.fmu"
    with zipfile.ZipFile(fmus["servo"]) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                name = describe(fmus["servo"]).outputs[0].name
                start = text.index(f'name="{name}"')
                at = text.index('valueReference="', start) + len('valueReference="')
                end = text.index('"', at)
                data = (text[:at] + vr + text[end:]).encode()
            zout.writestr(item.filename, data)
    with pytest.raises(ConfigError) as err:
        describe(bad)
    assert str(err.value) == (
        f"{bad}: modelDescription.xml: variable '{name}' has valueReference {vr}, "
        "not an unsigned 32-bit integer (0 .. 4294967295)"
    )


def _deflated_zeros(n_mib: int) -> tuple[bytes, int]:
    """A raw deflate stream of ``n_mib`` MiB of zeros and its CRC-32, made without
    compressing them all: a full flush leaves the compressor as new, so every MiB after it
    compresses to the same bytes (about 1 kB), repeated."""
    mib = bytes(1 << 20)
    co = zlib.compressobj(9, zlib.DEFLATED, -15)
    block = co.compress(mib) + co.flush(zlib.Z_FULL_FLUSH)
    again = co.compress(mib) + co.flush(zlib.Z_FULL_FLUSH)
    assert again == block  # the premise: each MiB compresses the same after a full flush
    stream = block * n_mib + co.flush(zlib.Z_FINISH)
    crc, big = 0, bytes(1 << 26)
    for _ in range(n_mib // 64):
        crc = zlib.crc32(big, crc)
    return stream, crc


def _zip_with(src: Path, dst: Path, name: str, stream: bytes, crc: int, size: int) -> None:
    """``src``'s members and one more, ``name``, whose deflate ``stream`` is written as it
    is (the zip format by hand: local headers, central directory, end record)."""
    members = []
    with zipfile.ZipFile(src) as zin:
        for item in zin.infolist():
            data = zin.read(item.filename)
            co = zlib.compressobj(6, zlib.DEFLATED, -15)
            members.append(
                (item.filename, co.compress(data) + co.flush(), zlib.crc32(data), len(data))
            )
    members.append((name, stream, crc, size))
    out, central = bytearray(), bytearray()
    for filename, body, c, n in members:
        raw = filename.encode()
        offset = len(out)
        out += struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, 8, 0, 0x21, c, len(body), n,
                           len(raw), 0) + raw + body  # fmt: skip
        central += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, 8, 0, 0x21, c,
                               len(body), n, len(raw), 0, 0, 0, 0, 0, offset) + raw  # fmt: skip
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(members), len(members), len(central),
                      len(out), 0)  # fmt: skip
    dst.write_bytes(bytes(out + central + end))


def test_a_2_mb_archive_that_unpacks_to_2_gib_is_refused_before_inflating(
    fmus: dict[str, Path], tmp_path: Path
) -> None:
    """The zip bomb as found: an FMU of about 2 MB with a member of 2 GiB of zeros, a valid
    archive (zipfile reads its first bytes back). Refused in one line, by name, before a
    byte is inflated, by ``describe`` and by the FMU block's extraction alike."""
    stream, crc = _deflated_zeros(2048)
    bomb = tmp_path / "bomb.fmu"
    _zip_with(fmus["servo"], bomb, "resources/zeros.bin", stream, crc, 2 << 30)
    assert 1 << 20 < bomb.stat().st_size < 3 << 20
    with zipfile.ZipFile(bomb) as zf:
        info = zf.getinfo("resources/zeros.bin")
        assert info.file_size == 2 << 30
        with zf.open(info) as member:
            assert member.read(1 << 20) == bytes(1 << 20)
    ratio = info.file_size / info.compress_size
    expected = (
        f"{bomb}: member 'resources/zeros.bin' would unpack {info.compress_size} bytes to "
        f"{2 << 30} (ratio {ratio:.0f} > 100, COSIM_FMU_MAX_RATIO): refused as a zip bomb"
    )
    with pytest.raises(ConfigError) as err:
        describe(bomb)
    assert str(err.value) == expected
    from cosim.blocks.fmu import FMU

    with pytest.raises(ConfigError) as err:
        FMU("f", path=str(bomb)).open()
    assert expected in str(err.value)
