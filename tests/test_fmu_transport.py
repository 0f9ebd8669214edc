"""FMU packaging (pythonfmu) and the fmpy-driven host: a unit inside an FMU steps, rolls back
through fmi2GetFMUstate / serialisation bit for bit, reports its failure text, and the FMU
passes `fmpy validate`. Each FMU run happens in its own process (see fmus/host.py)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fmus.build import build_fmu
from services.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]

DRIVER = textwrap.dedent("""
    import sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    from services.scene import load_scene
    from fmus.host import FmuUnit
    from services.protocol.unit import UnitError
    scene = load_scene({scenario!r})
    u = FmuUnit({fmu!r}, "dda", {{"pose": (scene.n_blocks, 3)}})
    ports = u.setup(scene)
    assert [p.name for p in ports.inputs] == ["pressure"], ports
    assert ports.inputs[0].shape == (scene.probes.count,)
    p = np.linspace(0.0, 1.0, scene.probes.count)
    u.step(0.0, 0.1, {{"pressure": p}})
    state = u.save()
    a = [u.step(0.1 * k, 0.1, {{"pressure": p}}) for k in range(1, 4)]
    u.restore(state)
    b = [u.step(0.1 * k, 0.1, {{"pressure": p}}) for k in range(1, 4)]
    for x, y in zip(a, b):
        assert np.array_equal(x["pose"], y["pose"]) and np.array_equal(x["count"], y["count"])
    assert b[-1]["count"][0] == 4.0
    try:
        u.step(0.4, 0.1, {{"pressure": p * np.nan}})
    except UnitError as exc:
        assert "unit 'dda'" in str(exc) and "non-finite pressure" in str(exc), exc
    else:
        raise AssertionError("a failing doStep must raise")
    u.close()
    print("OK")
""")


@pytest.fixture(scope="module")
def toy_fmu(tmp_path_factory) -> Path:
    scene = load_scene(ROOT / "scenarios/wall-flat.toml")
    return build_fmu(scene, "dda", tmp_path_factory.mktemp("fmu"), factory="toy_units:Integrator")


def test_fmu_passes_fmpy_validate(toy_fmu: Path) -> None:
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(toy_fmu)) == []


def test_fmu_steps_rolls_back_and_names_failures(toy_fmu: Path, tmp_path: Path) -> None:
    script = tmp_path / "drive.py"
    script.write_text(DRIVER.format(tests=str(ROOT / "tests"), fmu=str(toy_fmu),
                                    scenario=str(ROOT / "scenarios/wall-flat.toml")))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    assert proc.returncode == 0 and "OK" in proc.stdout, proc.stdout + proc.stderr


def test_fmu_built_for_another_scene_is_refused(toy_fmu: Path) -> None:
    from fmus.host import FmuUnit
    from services.protocol.unit import UnitError

    other = load_scene(ROOT / "scenarios/paper-caisson.toml")
    u = FmuUnit(toy_fmu, "dda", {"pose": (other.n_blocks, 3)})
    with pytest.raises(UnitError, match="built for another scenario"):
        u.setup(other)
