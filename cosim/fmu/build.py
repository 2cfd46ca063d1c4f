"""Build the FMUs written in C (``fmus/``) into ``.fmu`` archives with the system compiler.

Each FMU is a folder ``fmus/<name>/`` holding one C file of the model (its equations in
a comment, its variables, its ``MODEL`` table) and its hand-written model descriptions:
``modelDescription.xml`` (FMI 2.0) and, when the model has an FMI 3.0 build,
``modelDescription3.xml``. ``fmus/common/`` holds what every FMU shares: ``fmu.h`` (the
interface between a model and the FMI API), ``fmu_instance.c`` (life cycle, logging, FMU
states) and the two API layers ``fmi2_api.c`` and ``fmi3_api.c``; an FMI 3.0 build is the
same model source compiled against ``fmi3_api.c``.

:func:`build` does, for one FMU and FMI version:

1. the **GUID** (FMI 2.0 ``guid``, FMI 3.0 ``instantiationToken``): a fingerprint of the
   model description and the C sources (a name-based UUID of their SHA-256), written over
   the ``@GUID@`` placeholder of the model description and compiled into the binary as
   ``MODEL_GUID`` (through ``model_guid.h``), so the two always agree and change together;
2. ``cc -std=c11 -O2 -fPIC -shared -fvisibility=hidden -Wall -Wextra`` with the FMI headers
   that fmpy ships on the include path, into ``binaries/<platform>/<model>.so``
   (``linux64`` for FMI 2.0, ``x86_64-linux`` for FMI 3.0: the folder names fmpy expects);
3. a zip of ``modelDescription.xml``, the binary and ``sources/`` (every C file and header,
   so that another tool can compile the FMU for its platform), with fixed time stamps.

The result is ``fmus/build/<name>.fmu`` (FMI 2.0) or ``fmus/build/<name>_fmi3.fmu``
(FMI 3.0) unless ``out_dir`` says otherwise (from an installed copy, whose share folder
may be read-only: ``$COSIM_CACHE_DIR/fmus``, default ``~/.cache/cosim/fmus``). A build is
skipped when the archive is newer than every source. Compiler warnings become a
:class:`BuildWarning`; the shipped FMUs compile without any.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid
import warnings
import zipfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from cosim.errors import ConfigError, InputError, did_you_mean
from cosim.fmu.describe import binary_member

#: The FMI versions a model can be built for.
FMI_VERSIONS = (2, 3)

_DESCRIPTION = {2: "modelDescription.xml", 3: "modelDescription3.xml"}
_API = {2: "fmi2_api.c", 3: "fmi3_api.c"}
_COMMON_HEADERS = ("fmu.h", "fmu_instance.h")
_FLAGS = ("-std=c11", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_GUID_NAMESPACE = uuid.UUID("6ba7b811-9dad-11d1-80b4-00c04fd430c8")  # uuid.NAMESPACE_URL


class BuildError(ConfigError):
    """An FMU cannot be built: no C compiler, or its sources do not compile."""


class BuildWarning(UserWarning):
    """The C compiler warned about an FMU's sources."""


def fmu_sources(files: Callable[[str], Any] | None = None) -> Path:
    """The folder holding the FMU sources: ``fmus/`` of the source tree (a clone, an
    editable install), else the ``share/cosim/fmus`` that pyproject's data-files
    installed, found like the arm files (:func:`cosim.robot.model._shipped_arms`):
    where the distribution's file list says, or beside the installed package.
    ``files`` stands in for :func:`importlib.metadata.files`."""
    here = Path(__file__).resolve()
    tree = here.parents[2] / "fmus"
    if (tree / "common" / "fmu.h").is_file():
        return tree
    from importlib import metadata

    try:
        listed = (files or metadata.files)("armcosim") or []
    except metadata.PackageNotFoundError:
        listed = []
    candidates = [
        Path(f.locate()).resolve().parents[1]
        for f in listed
        if str(f).replace("\\", "/").endswith("share/cosim/fmus/common/fmu.h")
    ]
    site = here.parents[2]  # the directory holding the cosim package
    for base in (site, *site.parents[:3]):
        candidates.append(base / "share" / "cosim" / "fmus")
    for c in candidates:
        if (c / "common" / "fmu.h").is_file():
            return c
    return tree  # installed without its data: every name is then unknown


def default_out_dir(sources: Path | None = None) -> Path:
    """``fmus/build`` of the source tree; for an installed copy the user's cache
    (``$COSIM_CACHE_DIR/fmus``, default ``~/.cache/cosim/fmus``)."""
    sources = sources or fmu_sources()
    if os.access(sources, os.W_OK):
        return sources / "build"
    root = os.environ.get("COSIM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "cosim"
    )
    return Path(root) / "fmus"


def available(fmi_version: int = 2, sources: Path | None = None) -> tuple[str, ...]:
    """The names of the FMUs that can be built for ``fmi_version``, sorted."""
    sources = sources or fmu_sources()
    if not sources.is_dir():
        return ()
    name = _DESCRIPTION[_check_version(fmi_version)]
    return tuple(sorted(d.name for d in sources.iterdir() if (d / name).is_file()))


def fmu_path(name: str, out_dir: Path | None = None, fmi_version: int = 2) -> Path:
    """Where :func:`build` writes ``name`` (without building it)."""
    out = Path(out_dir) if out_dir is not None else default_out_dir()
    return out / (f"{name}.fmu" if fmi_version == 2 else f"{name}_fmi{fmi_version}.fmu")


def build(
    name: str,
    out_dir: str | os.PathLike[str] | None = None,
    fmi_version: int = 2,
    *,
    force: bool = False,
    models: str | os.PathLike[str] | None = None,
) -> Path:
    """Compile ``fmus/<name>`` and zip it into an FMU; returns the ``.fmu`` path.

    Parameters
    ----------
    name
        The FMU's folder under ``fmus/`` (``cosim.fmu.available()`` lists them).
    out_dir
        Where to write ``<name>.fmu`` (FMI 2.0) or ``<name>_fmi3.fmu``; created if
        missing. Default :func:`default_out_dir`.
    fmi_version
        2 (FMI 2.0 Co-Simulation or Model Exchange, as the model description says) or 3.
    force
        Rebuild even when the archive is newer than its sources.
    models
        The folder holding the model folders (default :func:`fmu_sources`, i.e.
        ``fmus/``); the shared ``common/`` sources always come from ``fmus/``. The tests
        build their own misbehaving FMUs from ``tests/fmu/hostile`` this way.

    Raises
    ------
    InputError
        ``unknown FMU 'x' ...; available: ...``, an FMI version other than 2 or 3, or an
        FMU without an FMI 3.0 model description.
    BuildError
        No C compiler (``$CC``, ``cc``, ``gcc``, ``clang``), the sources do not compile
        (the message quotes the compiler's first error line), the output cannot be written.
    """
    fmi_version = _check_version(fmi_version)
    sources = fmu_sources()
    folder = _model_folder(
        name, fmi_version, Path(models).resolve() if models is not None else sources
    )
    template = folder / _DESCRIPTION[fmi_version]
    common = sources / "common"
    c_files = [*sorted(folder.glob("*.c")), common / "fmu_instance.c", common / _API[fmi_version]]
    headers = sorted(folder.glob("*.h")) + [common / h for h in _COMMON_HEADERS]
    inputs = [template, *c_files, *headers, Path(__file__)]
    target = fmu_path(name, Path(out_dir) if out_dir is not None else None, fmi_version)
    if not force and target.is_file():
        newest = max(p.stat().st_mtime for p in inputs)
        if target.stat().st_mtime > newest:
            return target

    xml_text = template.read_text(encoding="utf-8")
    identifier = _model_identifier(xml_text, template)
    guid = _fingerprint(name, fmi_version, [template, *c_files, *headers])
    xml_text = xml_text.replace("@GUID@", guid)
    member = binary_member(fmi_version, identifier)
    compiler = _compiler()
    with tempfile.TemporaryDirectory(prefix=f"cosim-fmu-{name}-") as tmp:
        work = Path(tmp)
        guid_header = work / "model_guid.h"
        guid_header.write_text(f'#define MODEL_GUID "{guid}"\n', encoding="ascii")
        binary = work / member.rpartition("/")[2]
        command = [
            compiler,
            *_FLAGS,
            f"-I{common}",
            f"-I{_fmi_headers()}",
            f"-I{work}",
            *(
                str(p.relative_to(sources)) if p.is_relative_to(sources) else str(p)
                for p in c_files
            ),
            "-o",
            str(binary),
            "-lm",
        ]
        done = subprocess.run(command, cwd=sources, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise BuildError(
                f"the C sources do not compile: {_first_line(done.stderr, 'error')}",
                file=_shown(folder),
            )
        if "warning:" in done.stderr:
            warnings.warn(
                f"{_shown(folder)}: compiler warning: {_first_line(done.stderr, 'warning')}",
                BuildWarning,
                stacklevel=2,
            )
        members: list[tuple[str, bytes]] = [
            ("modelDescription.xml", xml_text.encode("utf-8")),
            (member, binary.read_bytes()),
        ]
        members += [(f"sources/{p.name}", p.read_bytes()) for p in [*c_files, *headers]]
        members.append(("sources/model_guid.h", guid_header.read_bytes()))
        if fmi_version == 3:
            members.append(
                ("sources/buildDescription.xml", _build_description(identifier, c_files))
            )
        _write_zip(target, members)
    return target


def build_all(
    names: Iterable[str] | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    fmi_version: int = 2,
    *,
    force: bool = False,
) -> list[Path]:
    """:func:`build` each of ``names`` (default: every FMU with a description for the
    version); every name is checked before the first compile."""
    return [build(name, out_dir, fmi_version, force=force) for name in resolve(names, fmi_version)]


def resolve(names: Iterable[str] | None, fmi_version: int = 2) -> list[str]:
    """``names`` checked (InputError for an unknown one, or one without a description
    for ``fmi_version``), or every FMU with a description for the version when None."""
    fmi_version = _check_version(fmi_version)
    sources = fmu_sources()
    chosen = list(available(fmi_version, sources) if names is None else names)
    for name in chosen:
        _model_folder(name, fmi_version, sources)
    return chosen


def _check_version(fmi_version: int) -> int:
    if fmi_version not in FMI_VERSIONS or isinstance(fmi_version, bool):
        raise InputError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    return int(fmi_version)


def _model_folder(name: str, fmi_version: int, sources: Path) -> Path:
    known = available(2, sources)
    if name not in known:
        raise InputError(
            f"unknown FMU '{name}'{did_you_mean(name, known)}; available: {', '.join(known)}"
        )
    folder = sources / name
    if not (folder / _DESCRIPTION[fmi_version]).is_file():
        with3 = ", ".join(available(3, sources)) or "none"
        raise InputError(
            f"FMU '{name}' has no FMI 3.0 model description ({_DESCRIPTION[3]}); "
            f"FMI 3.0 builds: {with3}"
        )
    return folder


def _model_identifier(xml_text: str, template: Path) -> str:
    try:
        root = ElementTree.fromstring(xml_text)
    except ElementTree.ParseError as exc:
        raise BuildError(f"not well-formed XML ({exc})", file=_shown(template)) from None
    for kind in ("CoSimulation", "ModelExchange"):
        element = root.find(kind)
        if element is not None and element.get("modelIdentifier"):
            return str(element.get("modelIdentifier"))
    raise BuildError("no CoSimulation or ModelExchange modelIdentifier", file=_shown(template))


def _fingerprint(name: str, fmi_version: int, files: list[Path]) -> str:
    digest = hashlib.sha256(f"{name}:fmi{fmi_version}".encode())
    for f in files:
        digest.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return "{" + str(uuid.uuid5(_GUID_NAMESPACE, "cosim-fmu:" + digest.hexdigest())) + "}"


def _fmi_headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def _compiler() -> str:
    candidates = [os.environ["CC"]] if os.environ.get("CC") else []
    candidates += ["cc", "gcc", "clang"]
    for c in candidates:
        found = shutil.which(c)
        if found:
            return found
    raise BuildError("no C compiler found (looked for $CC, cc, gcc and clang on PATH)")


def _first_line(stderr: str, kind: str) -> str:
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    for line in lines:
        if f"{kind}:" in line:
            return line
    return lines[0] if lines else "(no compiler output)"


def _shown(path: Path) -> str:
    """``fmus/<name>`` (or the path) for messages."""
    try:
        return str(path.relative_to(fmu_sources().parent))
    except ValueError:
        return str(path)


def _build_description(identifier: str, c_files: list[Path]) -> bytes:
    files = "\n".join(f'      <SourceFile name="{p.name}"/>' for p in c_files)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<fmiBuildDescription fmiVersion="3.0">\n'
        f'  <BuildConfiguration modelIdentifier="{identifier}">\n'
        '    <SourceFileSet language="C11">\n'
        f"{files}\n"
        "    </SourceFileSet>\n"
        "  </BuildConfiguration>\n"
        "</fmiBuildDescription>\n"
    ).encode()


def _write_zip(target: Path, members: list[tuple[str, bytes]]) -> None:
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=target.name, suffix=".tmp", dir=target.parent)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise BuildError(f"cannot write the FMU ({reason})", file=str(target)) from None
    try:
        with os.fdopen(fd, "wb") as raw, zipfile.ZipFile(raw, "w", zipfile.ZIP_DEFLATED) as zf:
            for arcname, data in members:
                info = zipfile.ZipInfo(arcname, date_time=_ZIP_TIME)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, data)
        os.replace(tmp, target)  # atomic: a concurrent reader sees the old or the new FMU
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
