"""The simulate / info / identify subcommands, in-process and as a real subprocess."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from rec_helpers import write_recording

from recordings import open_recording
from server.cli import main

ROOT = Path(__file__).resolve().parents[2]


def test_simulate_experiment_then_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "exp.mcap"
    rc = main(
        ["simulate", str(out), "--kind", "experiment", "--drive", "zCorr", "--duration-s", "20"]
    )
    assert rc == 0
    assert out.exists()
    truth = json.loads((tmp_path / "exp.truth.json").read_text())
    assert truth["excitation"] == "zCorr"
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "signals       xCorr, zCorr, tyCorr, xLvdt, zLvdt, tyLvdt" in text
    assert "duration      20.000 s (2000 messages)" in text
    assert "every record sound" in text


def test_simulate_ambient_scenario(tmp_path: Path) -> None:
    out = tmp_path / "amb.mcap"
    args = ["simulate", str(out), "--kind", "ambient", "--scenario", "dead_sensor"]
    assert main([*args, "--duration-s", "30"]) == 0
    truth = json.loads((tmp_path / "amb.truth.json").read_text())
    assert truth["scenario"]["name"] == "dead_sensor"
    assert open_recording(out).duration_s == pytest.approx(30.0)


def test_info_reports_damage_and_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "g.mcap"
    write_recording(good, 300)
    bad = tmp_path / "b.mcap"
    bad.write_bytes(good.read_bytes()[:6000])
    rc = main(["info", "--json", str(good), str(bad)])
    assert rc == 1
    reports = json.loads(capsys.readouterr().out)
    assert "damage" not in reports[0]
    assert reports[1]["damage_kind"] == "TruncatedRecordingError"
    assert "ends at byte 6000" in reports[1]["damage"]
    assert 0 < reports[1]["salvageable_messages"] < 600


def test_errors_are_one_line_without_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["info", str(tmp_path / "missing.mcap")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("modescope info: error: ")
    assert "missing.mcap" in err
    assert "Traceback" not in err
    rec = tmp_path / "r.mcap"
    write_recording(rec, 100)
    rc = main(["identify", str(rec), "--inputs", "xCorr", "--outputs", "fooLvdt", "-o", "m.json"])
    assert rc == 1
    err = capsys.readouterr().err
    assert err == (
        "modescope identify: error: r.mcap: no signal fooLvdt "
        "(signals: xCorr, zCorr, tyCorr, xLvdt, zLvdt, tyLvdt)\n"
    )


@pytest.mark.slow  # a fresh interpreter importing the server stack: seconds on a busy machine
def test_real_subprocess_of_the_console_script(tmp_path: Path) -> None:
    rec = tmp_path / "r.mcap"
    write_recording(rec, 100)
    exe = Path(sys.executable).with_name("modescope")
    proc = subprocess.run(
        [str(exe), "info", "--json", str(rec)], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["sample_rate_hz"] == 50.0
    proc = subprocess.run(
        [str(exe), "info", str(tmp_path / "nope.mcap")], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr


def test_identify_writes_a_model_document(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    paths = []
    for drive in ("xCorr", "zCorr"):
        p = tmp_path / f"{drive}.mcap"
        assert (
            main(
                [
                    "simulate",
                    str(p),
                    "--kind",
                    "experiment",
                    "--drive",
                    drive,
                    "--duration-s",
                    "120",
                ]
            )
            == 0
        )
        paths.append(str(p))
    out = tmp_path / "model.json"
    rc = main(
        [
            "identify",
            *paths,
            "--inputs",
            "xCorr,zCorr",
            "--outputs",
            "xLvdt,zLvdt,tyLvdt",
            "--order",
            "12",
            "-o",
            str(out),
        ]
    )
    assert rc == 0, capsys.readouterr().err
    doc = json.loads(out.read_text())
    assert doc["format"] == "modescope.model/1"
    assert doc["suspension"] == "WE"
    assert doc["inputs"] == ["xCorr", "zCorr"]
    # order 12 is 12 poles' states; in 120 s IP-x and IP-z (0.039, 0.043 Hz) share one
    # pole whose residue keeps rank 2 (xLvdt fit 52 % against 5 % with rank one)
    assert len(doc["A"]) >= 12
    text = capsys.readouterr().out
    assert "order 12" in text
    assert "frequency_hz" in text


def test_info_reads_a_foreign_recording_with_a_mapping(capsys: pytest.CaptureFixture[str]) -> None:
    foreign = Path(__file__).resolve().parent / "fixtures" / "foreign.mcap"
    rc = main(["info", "--json", "--map", "xLvdt=/ext/ip.pose.position.x", str(foreign)])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["signals"] == ["xLvdt"]
    assert report["sample_rate_hz"] == pytest.approx(20.0)
    assert main(["info", "--map", "xLvdt", str(foreign)]) == 1
    assert "expected SIGNAL=TOPIC.FIELD" in capsys.readouterr().err


def test_progress_bar_shows_only_after_its_delay() -> None:
    import io

    from recordings.cli import ProgressBar

    quiet = io.StringIO()
    bar = ProgressBar("work", stream=quiet, delay_s=3600)
    bar(0.5)
    bar.close()
    assert quiet.getvalue() == ""
    shown = io.StringIO()
    bar = ProgressBar("work", stream=shown, delay_s=0)
    bar(0.5)
    bar.close()
    text = shown.getvalue()
    assert "work [###############...............]  50.0%" in text
    assert text.endswith("100.0%\n")
