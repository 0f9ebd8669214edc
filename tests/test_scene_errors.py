"""Bad scenarios: each gets exit status 2 and one message that names the key at fault."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w

from orchestrator.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper-caisson.toml"


def _data() -> dict:
    return tomllib.loads(PAPER.read_text())


def _set(data: dict, dotted: str, value) -> dict:
    node = data
    keys = dotted.split(".")
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    node[keys[-1]] = value
    return data


def _drop(data: dict, dotted: str) -> dict:
    node = data
    keys = dotted.split(".")
    for k in keys[:-1]:
        node = node[k]
    del node[keys[-1]]
    return data


# (id, text of the bad file, a string the message must contain)
def _cases() -> list[tuple[str, str, str]]:
    d = tomli_w.dumps
    unit_gap = _data()
    x_rear = 15.96 * 13.0 + 12.0
    cases = [
        ("wrong-type", d(_set(_data(), "wave.height_m", "six")), "wave.height_m"),
        ("unknown-key", d(_set(_data(), "caisson.hieght_m", 13.0)), "caisson.hieght_m"),
        ("unknown-section", d(_set(_data(), "caison", {"height_m": 1.0})), "caison"),
        ("negative-size", d(_set(_data(), "armour.size_m", -1.0)), "armour.size_m"),
        ("porosity-one", d(_set(_data(), "porous_layer.porosity", 1.0)), "porous_layer.porosity"),
        ("porosity-zero", d(_set(_data(), "porous_layer.porosity", 0.0)), "porous_layer.porosity"),
        ("missing-key", d(_drop(_data(), "wave.height_m")), "wave.height_m"),
        ("missing-section", d(_drop(_data(), "wave")), "wave"),
        ("breaking-wave", d(_set(_data(), "wave.height_m", 8.5)), "wave.height_m"),
        ("caisson-outside", d(_set(_data(), "caisson.position_over_height", 19.0)),
         "caisson.position_over_height"),
        ("bad-shape", d(_set(_data(), "armour.shape", "dolos")), "armour.shape"),
        ("bad-material-ref", d(_set(_data(), "caisson.material", "steel")), "caisson.material"),
        ("poisson-half", d(_set(_data(), "materials.concrete.poisson_ratio", 0.5)),
         "materials.concrete.poisson_ratio"),
        ("tension-without-cohesion", d(_set(_data(), "contact.tensile_strength_Pa", 0.7e6)),
         "contact.tensile_strength_Pa"),
        ("gauge-outside-domain", d(_set(_data(), "gauges.x_over_caisson_height",
                                        [2.0, 11.0, 13.0, 14.0, 15.5, 20.0])),
         "gauges.x_over_caisson_height[5]"),
        ("gauge-count", d(_set(_data(), "gauges.names", ["P1", "P2"])), "gauges.names"),
        ("window-too-long", d(_set(_data(), "coupling.window_s", 100.0)), "coupling.window_s"),
        ("bad-scheme", d(_set(_data(), "coupling.scheme", "magic")), "coupling.scheme"),
        ("bad-fluid-model", d(_set(_data(), "fluid.model", "lbm")), "fluid.model"),
        ("porous-thicker-than-mound", d(_set(_data(), "porous_layer.thickness_m", 5.0)),
         "porous_layer.thickness_m"),
        ("overlapping-units", d(_set(unit_gap, "armour.positions_m",
                                     [[x_rear + 2.0 + 1.0 * k, 4.0] for k in range(6)])),
         "armour.positions_m"),
        ("invalid-toml", "[wave]\nheight_m = = 6\n", "invalid TOML"),
        ("not-a-table", "wave = 3\n", "wave"),
        ("empty-file", "", "meta"),
    ]
    return cases


CASES = _cases()


def test_at_least_twelve_distinct_bad_files() -> None:
    assert len({c[1] for c in CASES}) >= 12


@pytest.mark.parametrize(("case", "text", "key"), CASES, ids=[c[0] for c in CASES])
def test_bad_scenario_exits_2_naming_the_key(case, text, key, tmp_path, capsys) -> None:
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    rc = main(["scene", str(path)])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert key in err, err
    assert "Traceback" not in err


def test_missing_file_exits_2(tmp_path, capsys) -> None:
    rc = main(["scene", str(tmp_path / "nope.toml")])
    err = capsys.readouterr().err
    assert rc == 2 and "not found" in err


def test_bad_override_exits_2(capsys) -> None:
    rc = main(["scene", str(PAPER), "--set", "armour.size_m=-2"])
    assert rc == 2 and "armour.size_m" in capsys.readouterr().err
    rc = main(["scene", str(PAPER), "--set", "no-equals-sign"])
    assert rc == 2 and "KEY=VALUE" in capsys.readouterr().err


def test_real_process_exit_status_and_no_traceback(tmp_path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(_set(_data(), "armour.count", "many")))
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "scene", str(path)],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )
    assert proc.returncode == 2
    assert "armour.count" in proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout


def test_units_that_do_not_fit_on_the_berm_are_refused(capsys) -> None:
    rc = main(["scene", str(PAPER), "--set", "armour.size_m=3.5", "--set",
               "armour.layout=pyramid"])
    err = capsys.readouterr().err
    assert rc == 2 and "mound.shoreward_berm_m" in err and "needs" in err


def test_slope_units_that_run_off_the_domain_are_refused(capsys) -> None:
    """layout=slope lays units along the ground to the domain's end, and no further."""
    rc = main(["scene", str(PAPER), "--set", "armour.count=40"])
    err = capsys.readouterr().err
    assert rc == 2 and "armour.layout" in err and "domain.length_m" in err
    assert "Traceback" not in err
