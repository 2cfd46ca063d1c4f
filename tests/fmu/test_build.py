"""cosim.fmu.build: what goes into an FMU, caching, and the one-line errors."""

from __future__ import annotations

import importlib
import os
import re
import shutil
import time
import zipfile
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from cosim.errors import ConfigError, InputError
from cosim.fmu.build import BuildError, available, build, fmu_sources

# the module (the package's `build` attribute is the function of the same name)
build_module = importlib.import_module("cosim.fmu.build")

NAMES = (
    "bouncing_ball",
    "dahlquist",
    "faulty",
    "feedthrough",
    "me_only",
    "servo",
    "stair",
    "typed",
    "vanderpol",
)
NAMES3 = ("bouncing_ball", "dahlquist", "faulty", "servo", "stair", "vanderpol")


def test_every_fmu_is_built_and_passes_fmpy_validation(fmus: dict[str, Path]) -> None:
    assert available(2) == NAMES
    assert available(3) == NAMES3
    assert set(fmus) == {*NAMES, *(f"{n}_fmi3" for n in NAMES3)}
    for key, path in fmus.items():
        assert validate_fmu(str(path)) == [], key


def test_the_archive_holds_the_description_the_binary_and_the_sources(
    fmus: dict[str, Path],
) -> None:
    with zipfile.ZipFile(fmus["servo"]) as zf:
        names = set(zf.namelist())
        xml = zf.read("modelDescription.xml").decode()
        guid_h = zf.read("sources/model_guid.h").decode()
    assert {
        "modelDescription.xml",
        "binaries/linux64/servo.so",
        "sources/servo.c",
        "sources/fmi2_api.c",
        "sources/fmu_instance.c",
        "sources/fmu.h",
        "sources/fmu_instance.h",
        "sources/model_guid.h",
    } == names
    guid = re.search(r'guid="(\{[0-9a-f-]{36}\})"', xml)
    assert guid
    assert f'#define MODEL_GUID "{guid.group(1)}"' in guid_h
    with zipfile.ZipFile(fmus["servo_fmi3"]) as zf:
        names3 = set(zf.namelist())
        xml3 = zf.read("modelDescription.xml").decode()
    assert "binaries/x86_64-linux/servo.so" in names3
    assert "sources/fmi3_api.c" in names3
    assert "sources/buildDescription.xml" in names3
    token = re.search(r'instantiationToken="(\{[0-9a-f-]{36}\})"', xml3)
    assert token
    assert token.group(1) != guid.group(1)  # a different description, a new token


def test_builds_are_cached_until_a_source_changes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tree = tmp_path / "fmus"
    shutil.copytree(fmu_sources(), tree, ignore=shutil.ignore_patterns("build"))
    monkeypatch.setattr(build_module, "fmu_sources", lambda files=None: tree)
    first = build("feedthrough", tmp_path / "out")
    stamp = first.stat().st_mtime_ns
    guid = _guid(first)
    assert build("feedthrough", tmp_path / "out").stat().st_mtime_ns == stamp  # cached
    source = tree / "feedthrough" / "feedthrough.c"
    time.sleep(0.01)
    source.write_text(source.read_text() + "\n/* edited */\n")
    rebuilt = build("feedthrough", tmp_path / "out")
    assert rebuilt.stat().st_mtime_ns != stamp
    assert _guid(rebuilt) != guid  # the fingerprint follows the sources
    assert build("feedthrough", tmp_path / "out", force=True).stat().st_mtime_ns >= stamp


def _guid(path: Path) -> str:
    with zipfile.ZipFile(path) as zf:
        return re.search(r'guid="([^"]+)"', zf.read("modelDescription.xml").decode()).group(1)


def test_an_unknown_name_lists_the_available_ones() -> None:
    with pytest.raises(InputError) as err:
        build("srvo")
    assert str(err.value) == (
        "unknown FMU 'srvo' (did you mean 'servo'?); available: bouncing_ball, dahlquist, "
        "faulty, feedthrough, me_only, servo, stair, typed, vanderpol"
    )
    with pytest.raises(InputError) as err:
        build("feedthrough", fmi_version=3)
    assert str(err.value) == (
        "FMU 'feedthrough' has no FMI 3.0 model description "
        "(modelDescription3.xml); FMI 3.0 builds: bouncing_ball, dahlquist, faulty, servo, "
        "stair, vanderpol"
    )
    with pytest.raises(InputError, match=r"^fmi_version must be 2 or 3, got 4$"):
        build("servo", fmi_version=4)


def test_no_compiler_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # nothing on it
    monkeypatch.delenv("CC", raising=False)
    with pytest.raises(BuildError) as err:
        build("servo", tmp_path, force=True)
    assert str(err.value) == "no C compiler found (looked for $CC, cc, gcc and clang on PATH)"
    assert isinstance(err.value, ConfigError)


def test_a_compile_error_quotes_the_compilers_first_error_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tree = tmp_path / "fmus"
    shutil.copytree(fmu_sources(), tree, ignore=shutil.ignore_patterns("build"))
    monkeypatch.setattr(build_module, "fmu_sources", lambda files=None: tree)
    source = tree / "typed" / "typed.c"
    source.write_text(source.read_text().replace("->steps++;", "->steps++"))
    with pytest.raises(BuildError) as err:
        build("typed", tmp_path / "out")
    message = str(err.value)
    assert message.startswith("fmus/typed: the C sources do not compile: typed/typed.c:")
    assert re.search(r"typed\.c:\d+:\d+: error: expected .;. before .return.$", message)
    assert "\n" not in message
    assert not (tmp_path / "out" / "typed.fmu").exists()


def test_a_compiler_warning_is_a_build_warning(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tree = tmp_path / "fmus"
    shutil.copytree(fmu_sources(), tree, ignore=shutil.ignore_patterns("build"))
    monkeypatch.setattr(build_module, "fmu_sources", lambda files=None: tree)
    source = tree / "typed" / "typed.c"
    source.write_text(
        source.read_text().replace(
            "static void reset(void *model) {", "static void reset(void *model) {\n    int unused;"
        )
    )
    with pytest.warns(
        build_module.BuildWarning, match=r"typed\.c:\d+:\d+: warning: unused variable"
    ):
        path = build("typed", tmp_path / "out")
    assert path.is_file()


def test_the_output_directory_must_be_writable(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(BuildError, match=r"cannot write the FMU"):
        build("feedthrough", blocker / "sub", force=True)


def test_an_installed_copy_finds_the_sources_in_share(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    site = tmp_path / "prefix" / "lib" / "python3" / "site-packages"
    fake = site / "cosim" / "fmu" / "build.py"  # no fmus/ above it
    share = tmp_path / "prefix" / "share" / "cosim" / "fmus"
    shutil.copytree(fmu_sources(), share, ignore=shutil.ignore_patterns("build"))
    monkeypatch.setattr(build_module, "__file__", str(fake))

    class Listed:
        def __init__(self, rel: str):
            self.rel = rel

        def __str__(self) -> str:
            return self.rel

        def locate(self) -> Path:
            return site / self.rel

    record = [Listed("cosim/__init__.py"), Listed("../../../share/cosim/fmus/common/fmu.h")]
    assert build_module.fmu_sources(lambda dist: record) == share.resolve()
    assert build_module.fmu_sources(lambda dist: record[:1]) == share  # beside the package
    os.chmod(share, 0o555)
    try:
        monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / "cache"))
        if not os.access(share, os.W_OK):  # root writes anyway
            assert build_module.default_out_dir(share) == tmp_path / "cache" / "fmus"
    finally:
        os.chmod(share, 0o755)


def test_importing_cosim_fmu_and_the_cli_does_not_import_fmpy() -> None:
    import subprocess
    import sys

    code = (
        "import sys, cosim.fmu; from cosim.cli import build_parser; build_parser(); "
        "print('fmpy' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"
