"""`cosim figures`, `cosim diagram` and `cosim animate` end to end: the files written,
what they print, and bad input as one line with exit code 2."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cosim.cli import main
from cosim.core.results import Results
from cosim.figures.registry import FIGURES
from cosim.robot.trajectory import quintic

ROOT = Path(__file__).resolve().parents[2]
SERVO = ROOT / "models" / "diagrams" / "servo_tf.toml"


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith("cosim: error: "), err
    return err.strip()


# ------------------------------------------------------------------------------ figures


def test_figures_writes_every_registered_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "figs"
    assert main(["figures", "--out", str(out), "--dpi", "40", "--quick"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(FIGURES) + 1
    # one line per figure as it is written (on several processes: in the order they end)
    written = []
    for line in lines[:-1]:
        found = re.fullmatch(rf"wrote {re.escape(str(out))}/(\w+)\.png  \(\d+\.\d\d s\)", line)
        assert found, line
        written.append(found.group(1))
    assert sorted(written) == sorted(FIGURES)
    for name in FIGURES:
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert re.fullmatch(rf"{len(FIGURES)} figures in \d+\.\d s", lines[-1])


def test_figures_only_and_format(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["figures", "--out", str(tmp_path), "--only", "joint_trajectories",
                 "--format", "pdf"])  # fmt: skip
    assert code == 0
    assert [p.name for p in tmp_path.iterdir()] == ["joint_trajectories.pdf"]
    assert capsys.readouterr().out.splitlines()[-1].startswith("1 figure in ")


def test_figures_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["figures", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[1] for line in lines] == list(FIGURES)


def test_figures_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["figures", "--only", "arm_pose", "--out", str(tmp_path)]) == 2
    assert _one_line_error(capsys).startswith(
        "cosim: error: unknown figure 'arm_pose' (did you mean 'arm_poses'?); figures: "
    )
    blocked = tmp_path / "file"
    blocked.write_text("")
    assert main(["figures", "--out", str(blocked / "sub")]) == 2
    assert _one_line_error(capsys) == (
        f"cosim: error: --out '{blocked / 'sub'}': cannot create the output directory "
        "(Not a directory)"
    )
    assert main(["figures", "--format", "jpg"]) == 2
    assert "invalid choice: 'jpg'" in _one_line_error(capsys)
    assert main(["figures", "--arm", str(tmp_path / "none.toml")]) == 2
    assert "none.toml" in _one_line_error(capsys)


# ------------------------------------------------------------------------------ diagram


def test_diagram_writes_an_svg_with_every_block(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sub" / "servo.svg"
    assert main(["diagram", str(SERVO), "-o", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}  (4 blocks, 4 connections)"
    text = out.read_text()
    assert text.lstrip().startswith("<?xml")
    for name in ("ref", "err", "ctl", "joint", "y [1]", "TransferFunction"):
        assert f">{name}<" in text  # text stays text in the svg


@pytest.mark.parametrize("suffix", [".png", ".pdf"])
def test_diagram_other_formats(tmp_path: Path, suffix: str) -> None:
    out = tmp_path / f"d{suffix}"
    assert main(["diagram", str(SERVO), "-o", str(out), "--scheme", "jacobi"]) == 0
    assert out.read_bytes()[:4] in (b"\x89PNG", b"%PDF")


def test_diagram_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "none.toml"
    assert main(["diagram", str(missing), "-o", str(tmp_path / "d.svg")]) == 2
    assert _one_line_error(capsys) == f"cosim: error: {missing}: no such diagram file"
    assert main(["diagram", str(SERVO), "-o", str(tmp_path / "d.txt")]) == 2
    assert _one_line_error(capsys) == (
        f"cosim: error: -o '{tmp_path / 'd.txt'}': expected a file ending in .svg, .png or .pdf"
    )
    blocked = tmp_path / "file"
    blocked.write_text("")
    assert main(["diagram", str(SERVO), "-o", str(blocked / "d.svg")]) == 2
    assert _one_line_error(capsys) == (
        f"cosim: error: -o '{blocked / 'd.svg'}': '{blocked}' is not a directory"
    )
    assert main(["diagram", str(SERVO), "-o", str(tmp_path)]) == 2  # a directory
    assert "expected a file ending in" in _one_line_error(capsys)
    bad = tmp_path / "bad.toml"
    bad.write_text(SERVO.read_text().replace('"joint.y -> err.u2",', ""))
    assert main(["diagram", str(bad), "-o", str(tmp_path / "d.svg")]) == 2
    assert "err.u2" in _one_line_error(capsys)  # the unconnected input, named
    assert not (tmp_path / "d.svg").exists()
    assert main(["diagram", str(SERVO)]) == 2
    assert "-o/--output" in _one_line_error(capsys)


# ------------------------------------------------------------------------------ animate


@pytest.fixture
def run_file(tmp_path: Path) -> Path:
    t = np.arange(1501) * 0.001  # 1.5 s
    q_ref = quintic([0.0, -1.57, 1.57, -1.57, -1.57, 0.0], [1.0, -1.0, 1.0, -2.0, -1.0, 0.8],
                    1.2).sample(t)[0]  # fmt: skip
    q = q_ref + 0.01 * np.sin(6.0 * t)[:, None]
    r = Results(t, np.hstack([q, q_ref, q[:, :2]]),
                {"arm.q": (0, 6), "planner.q": (6, 6), "pid.u": (12, 2)},
                metadata={"name": "arm_run"})  # fmt: skip
    return r.save(tmp_path / "run.npz")


def test_animate_writes_a_gif_with_one_frame_per_step(
    run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "arm.gif"
    assert main(["animate", str(run_file), "-o", str(out), "--fps", "6", "--dpi", "30"]) == 0
    assert capsys.readouterr().out.strip() == (
        f"wrote {out}  (10 frames at 6 fps; arm.q, reference planner.q)"
    )
    with Image.open(out) as im:
        assert im.n_frames == 10  # floor(1.5 * 6) + 1


def test_animate_bad_input(
    run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gif = str(tmp_path / "a.gif")
    assert main(["animate", str(tmp_path / "none.npz"), "-o", gif]) == 2
    assert _one_line_error(capsys) == f"cosim: error: {tmp_path / 'none.npz'}: no such results file"
    assert main(["animate", str(run_file), "-o", gif, "--signal", "arm.qd"]) == 2
    assert (
        _one_line_error(capsys) == "cosim: error: unknown signal 'arm.qd' (did you mean 'arm.q'?)"
    )
    assert main(["animate", str(run_file), "-o", gif, "--signal", "pid.u"]) == 2
    assert _one_line_error(capsys) == (
        "cosim: error: signal 'pid.u': expected 6 channels (one per joint of UR5e), got 2"
    )
    assert main(["animate", str(run_file), "-o", gif, "--reference", "ref.q"]) == 2
    assert _one_line_error(capsys).startswith("cosim: error: unknown signal 'ref.q'")
    assert main(["animate", str(run_file), "-o", str(tmp_path / "a.avi")]) == 2
    assert _one_line_error(capsys) == (
        f"cosim: error: -o '{tmp_path / 'a.avi'}': expected a file ending in .gif or .mp4"
    )
    blocked = tmp_path / "file"
    blocked.write_text("")
    assert main(["animate", str(run_file), "-o", str(blocked / "x" / "a.gif")]) == 2
    assert _one_line_error(capsys) == (
        f"cosim: error: -o '{blocked / 'x' / 'a.gif'}': '{blocked}' is not a directory"
    )
    assert main(["animate", str(run_file), "-o", gif, "--fps", "0"]) == 2
    assert "must be finite and > 0, got 0" in _one_line_error(capsys)
    if shutil.which("ffmpeg") is None:
        mp4 = tmp_path / "a.mp4"
        assert main(["animate", str(run_file), "-o", str(mp4)]) == 2
        assert _one_line_error(capsys) == (
            f"cosim: error: '{mp4}': writing .mp4 needs ffmpeg, which is not installed "
            "(install it, or write a .gif)"
        )
    assert not (tmp_path / "a.gif").exists()


def test_every_command_has_help_with_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("figures", "diagram", "animate"):
        with pytest.raises(SystemExit) as exc:
            main([command, "--help"])
        assert exc.value.code == 0
        text = capsys.readouterr().out
        assert "example" in text
        assert f"cosim {command} " in text
