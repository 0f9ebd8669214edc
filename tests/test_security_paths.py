"""Paths stay where they belong (services/scene/paths.py): an OpenFOAM case folder is only ever
inside the run's output folder, only a folder the tool made (its marker file) is deleted, and a
name that becomes a path cannot climb out of out/. Through the real `cosim run`."""

from __future__ import annotations

import pytest

from orchestrator.cli import main
from services.fluid.models.openfoam.environment import unavailable_reason
from services.scene.errors import ScenarioError
from services.scene.paths import MARKER, fresh_dir, inside, safe_name

# SGN on the paper scene although it neglects the overtopping (its validity envelope
# refuses the scene; these tests are not about the fluid)
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
SCEN = "scenarios/paper-caisson.toml"
# SGN on the paper scene for speed: outside its measured envelope, so it must be asked for
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
SHORT = ["--set", "coupling.duration_s=0.05", "--no-progress"]


def _precious(root):
    d = root / "precious"
    d.mkdir()
    (d / "thesis.tex").write_text("years of work")
    return d


@pytest.mark.parametrize("where", ["absolute", "dotdot"])
def test_openfoam_case_dir_outside_the_run_folder_is_refused(tmp_path, capsys, where) -> None:
    """The issue's setup: fluid.openfoam_case_dir naming a folder the tool did not make. The
    run is refused before anything is written there, and the folder keeps its files."""
    d = _precious(tmp_path)
    value = str(d) if where == "absolute" else "../precious"
    code = main(["run", SCEN, "--fluid", "openfoam", "--out", str(tmp_path / "run"), *SHORT,
                 "--set", f'fluid.openfoam_case_dir="{value}"'])
    assert code == 2
    err = capsys.readouterr().err
    assert "[fluid.openfoam_case_dir]" in err and "inside the run's output folder" in err
    assert (d / "thesis.tex").read_text() == "years of work"


@pytest.mark.skipif(bool(unavailable_reason()), reason="OpenFOAM is not installed")
def test_unmarked_case_dir_inside_the_run_folder_is_not_deleted(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    out.mkdir()
    d = _precious(out)
    code = main(["run", SCEN, "--fluid", "openfoam", "--out", str(out), *SHORT,
                 "--set", 'fluid.openfoam_case_dir="precious"'])
    assert code == 2
    err = capsys.readouterr().err
    assert "[fluid.openfoam_case_dir]" in err and "was not made by cosim" in err
    assert (d / "thesis.tex").read_text() == "years of work"
    assert not (d / MARKER).exists()


def test_fresh_dir_replaces_only_what_it_made(tmp_path) -> None:
    made = fresh_dir(tmp_path / "case", "k")
    (made / "old").write_text("x")
    again = fresh_dir(tmp_path / "case", "k")  # marked: replaced
    assert (again / MARKER).is_file() and not (again / "old").exists()
    user = _precious(tmp_path)
    with pytest.raises(ScenarioError, match=r"\[k\].*not made by cosim"):
        fresh_dir(user, "k")
    link = tmp_path / "link"
    link.symlink_to(made)
    with pytest.raises(ScenarioError, match="not a folder the tool made"):
        fresh_dir(link, "k")
    (tmp_path / "file").write_text("f")
    with pytest.raises(ScenarioError):
        fresh_dir(tmp_path / "file", "k")
    assert (user / "thesis.tex").exists() and (tmp_path / "file").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert (fresh_dir(empty, "k") / MARKER).is_file()


def test_inside_refuses_escapes(tmp_path) -> None:
    assert inside(tmp_path, "a/b", "k") == tmp_path / "a" / "b"
    (tmp_path / "out").symlink_to("/")
    for bad in ("/etc", "../x", "a/../../x", "~/x", "", "out/etc"):
        with pytest.raises(ScenarioError, match=r"\[k\]"):
            inside(tmp_path, bad, "k")


def test_names_that_become_paths_are_sanitised() -> None:
    for name in ("../../..", "..", "/etc/passwd", "a/b", ".hidden", "x\x00y", "é"):
        s = safe_name(name)
        assert "/" not in s and "\x00" not in s and not s.startswith(".") and s
    assert safe_name("paper-caisson") == "paper-caisson"


def test_meta_name_cannot_climb_out_of_out(tmp_path, monkeypatch, capsys) -> None:
    """`meta.name = "../../.."` with no --out: the run lands in ./out/<sanitised name>."""
    monkeypatch.chdir(tmp_path)
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = main(["run", str(root / SCEN), *SGN, *SHORT,
                 "--set", 'meta.name="../../.."', "--set", 'output.dir=""'])
    assert code == 0, capsys.readouterr().err
    runs = list(tmp_path.rglob("run.mcap"))
    assert len(runs) == 1 and runs[0].parent.parent == tmp_path / "out"
    assert runs[0].parent.name == "_.._.."
