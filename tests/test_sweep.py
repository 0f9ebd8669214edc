"""`cosim sweep`: a 2x2 sweep of the paper scene (SGN + DDA, a few windows) on the local process
pool and on a Dask LocalCluster, with one variant that fails (0.3 s is not a whole number of
0.2 s windows): the table has one row per variant with the varied keys and the run's summary
fields, the failed row carries its error, the others complete, and a rerun reuses the
completed variants (their resolved scenario hash matches) and reruns only the failed one."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from orchestrator.cli import main as cosim
from orchestrator.studies.variants import expand, folder_name, parse_axis, split_values

# SGN on the paper scene although it neglects the overtopping (its validity envelope
# refuses the scene; these tests are not about the fluid)
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
SCENARIO = "scenarios/paper-caisson.toml"
# SGN is outside its measured envelope on the paper scene; these sweeps use it for speed
SGN_ANYWAY = ["--set", "fluid.proceed_outside_validity=true"]
ARGS = [SCENARIO, "--fluid", "sgn", *SGN_ANYWAY, "--vary", "coupling.duration_s=0.2,0.3",
        "--vary", "coupling.window_s=0.1,0.2", "--no-progress"]
FAILING = (0.3, 0.2)


def _rows(out: Path) -> list[dict]:
    return json.loads((out / "sweep.json").read_text())["rows"]


def check_table(out: Path) -> list[dict]:
    rows = _rows(out)
    assert len(rows) == 4
    combos = {(r["coupling.duration_s"], r["coupling.window_s"]) for r in rows}
    assert combos == {(0.2, 0.1), (0.2, 0.2), (0.3, 0.1), (0.3, 0.2)}
    for r in rows:
        d, w = r["coupling.duration_s"], r["coupling.window_s"]
        folder = out / r["folder"]
        assert folder.parent == out
        if (d, w) == FAILING:
            assert r["status"] == "failed"
            assert "coupling.window_s" in r["error"] and "whole number" in r["error"]
            continue
        assert r["status"] == "completed", r["error"]
        assert r["error"] == ""
        # summary fields of the run itself, flattened into the row
        summary = json.loads((folder / "summary.json").read_text())
        assert r["windows"] == round(d / w) == summary["windows"]
        assert r["simulated_s"] == pytest.approx(d)
        assert r["caisson.max_sliding_m"] == summary["caisson"]["max_sliding_m"]
        assert "peak_force.horizontal_N_per_m" in r
        assert r["fluid_model"] == "sgn"
        for f in ("run.mcap", "scenario.toml", "summary.json", "run.log", "variant.json"):
            assert (folder / f).is_file(), f
    with open(out / "sweep.csv", newline="") as f:
        csv_rows = list(csv.DictReader(f))
    assert len(csv_rows) == 4
    assert {r["status"] for r in csv_rows} == {"completed", "failed"}
    return rows


def check_rerun(out: Path, argv: list[str]) -> None:
    before = {r["folder"]: (out / r["folder"] / "run.mcap").stat().st_mtime_ns
              for r in _rows(out) if r["status"] == "completed"}
    assert cosim(argv) == 1  # the failing variant still fails
    rows = _rows(out)
    assert len(rows) == 4
    for r in rows:
        if (r["coupling.duration_s"], r["coupling.window_s"]) == FAILING:
            assert r["status"] == "failed" and not r["reused"]
        else:
            assert r["status"] == "completed" and r["reused"]
            assert (out / r["folder"] / "run.mcap").stat().st_mtime_ns == before[r["folder"]]


def test_sweep_local_pool(tmp_path):
    out = tmp_path / "sweep"
    argv = ["sweep", *ARGS, "--workers", "2", "--out", str(out)]
    assert cosim(argv) == 1  # a failed variant makes the exit status 1
    check_table(out)
    assert (out / "sweep.parquet").is_file()
    check_rerun(out, argv)
    # another shared setting changes every resolved scenario: nothing is reused
    assert cosim([*argv, "--set", "contact.friction_coefficient=0.5"]) == 1
    assert not any(r["reused"] for r in _rows(out))


@pytest.mark.slow
def test_sweep_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "sweep"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        argv = ["sweep", *ARGS, "--dask", cluster.scheduler_address, "--out", str(out)]
        assert cosim(argv) == 1
        check_table(out)
        check_rerun(out, argv)


def test_parquet_table_matches_json(tmp_path):
    """The Parquet table (when pyarrow is there) holds the same rows as the JSON one."""
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "s"
    assert cosim(["sweep", SCENARIO, "--fluid", "sgn", *SGN_ANYWAY, "--set",
                  "coupling.duration_s=0.2", "--vary", "coupling.window_s=0.1,0.2",
                  "--no-progress", "--workers", "1", "--out", str(out)]) == 0
    table = pq.read_table(out / "sweep.parquet").to_pylist()
    rows = _rows(out)
    assert [t["coupling.window_s"] for t in table] == [r["coupling.window_s"] for r in rows]
    assert [t["windows"] for t in table] == [r["windows"] for r in rows]


def test_variant_folders_stay_inside():
    for values in ({"a": '"../../etc"'}, {"a": '"/abs/path"'}, {"..": ".."}, {"a": '"x\\y"'}):
        name = folder_name(values)
        assert "/" not in name and "\\" not in name and not name.startswith(".")
        assert (Path("/sweep") / name).resolve().parent == Path("/sweep")
    # values that sanitise alike still get distinct folders
    assert folder_name({"a": '"x/y"'}) != folder_name({"a": '"x_y"'})


def test_vary_parsing():
    assert split_values("[1, 2],[3, 4]") == ["[1, 2]", "[3, 4]"]
    assert split_values('"a,b",c') == ['"a,b"', "c"]
    axis = parse_axis("mound.seaward_slope=1,2,3,4")
    assert axis.values == ("1", "2", "3", "4")
    vs = expand([axis, parse_axis('armour.shape="cube","tetrapod"')])
    assert len(vs) == 8
    assert vs[1].parsed() == {"mound.seaward_slope": 1, "armour.shape": "tetrapod"}


@pytest.mark.parametrize("bad", ["mound.seaward_slope", "=1,2", "a.b=1,,2", "a.b=1,1"])
def test_vary_errors_exit_2(bad, capsys):
    assert cosim(["sweep", SCENARIO, "--vary", bad, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--vary" in err and "Traceback" not in err


def _timed(spec):
    """A sweep task that only records when it ran (for the core-budget test)."""
    import time

    folder = Path(spec.folder)
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    time.sleep(0.3)
    (folder / "summary.json").write_text(json.dumps({"t0": t0, "t1": time.monotonic()}))
    return True, "", ""


def test_openfoam_variants_reserve_the_cores_of_their_ranks(tmp_path):
    """An OpenFOAM variant reserves the ranks fluid.processes starts (1 by default), any other
    model one: with a budget of 2, two processes = 2 variants never overlap, two SGN variants
    do."""
    from concurrent.futures import ThreadPoolExecutor

    from orchestrator.studies.sweep import Pool, fluid_cores, run_sweep
    from services.scene.builder import load_scene

    assert fluid_cores(load_scene(SCENARIO, ['fluid.model="openfoam"'])) == ("openfoam", 1)
    assert fluid_cores(load_scene(SCENARIO, ['fluid.model="openfoam"', "fluid.processes=2"])) \
        == ("openfoam", 2)
    assert fluid_cores(load_scene(SCENARIO, ['fluid.model="sgn"', "fluid.processes=2"])) == \
        ("sgn", 1)
    spans = {}
    for model in ("openfoam", "sgn"):
        pool = Pool(ThreadPoolExecutor(4), 2, False, "threads")
        try:
            res = run_sweep(SCENARIO, expand([parse_axis("contact.friction_coefficient=0.5,0.6")],
                                             [f'fluid.model="{model}"', "fluid.processes=2"]),
                            tmp_path / model, pool, task=f"{__name__}:_timed", progress=False,
                            log=lambda s: None)
        finally:
            pool.close()
        assert [r["cores"] for r in res.rows] == ([2, 2] if model == "openfoam" else [1, 1])
        a, b = (json.loads((tmp_path / model / r["folder"] / "summary.json").read_text())
                for r in res.rows)
        spans[model] = min(a["t1"], b["t1"]) - max(a["t0"], b["t0"])  # > 0: they overlapped
    assert spans["openfoam"] < 0 < spans["sgn"]


def _one_variant_sweep(out: Path) -> tuple[list[str], Path, dict]:
    """A completed one-variant sweep into `out`: its argv, variant folder and variant.json."""
    argv = ["sweep", SCENARIO, "--fluid", "sgn", *SGN_ANYWAY, "--set", "coupling.duration_s=0.2",
            "--vary", "coupling.window_s=0.1", "--no-progress", "--workers", "1",
            "--out", str(out)]
    assert cosim(argv) == 0
    (row,) = _rows(out)
    folder = out / row["folder"]
    return argv, folder, json.loads((folder / "variant.json").read_text())


def test_unfinished_variant_is_rerun_and_foreign_folder_refused(tmp_path, capsys):
    """A variant folder left by a sweep stopped mid-run (variant.json "started", a partial
    summary) is replaced; a folder the sweep did not make is never touched."""
    out = tmp_path / "s"
    argv, folder, rec = _one_variant_sweep(out)
    (folder / "variant.json").write_text(json.dumps({**rec, "status": "started"}))
    (folder / "summary.json").write_text("{")
    assert cosim(argv) == 0
    (row,) = _rows(out)
    assert row["status"] == "completed" and not row["reused"]
    assert json.loads((folder / "summary.json").read_text())["status"] == "completed"
    # a folder of the same name that the sweep did not make: refused, left as it is
    (folder / "variant.json").unlink()
    (folder / "mine.txt").write_text("keep")
    assert cosim(argv) == 2
    assert "not made by cosim sweep" in capsys.readouterr().err
    assert (folder / "mine.txt").read_text() == "keep"


def test_completed_run_is_reused_by_its_stored_scenario_and_never_deleted(tmp_path):
    """A completed variant is reused when the scenario it stored matches, even if the hash
    its variant.json recorded is stale (the schema gained a key with a default since); a
    completed run of another scenario in the variant's folder is moved aside, not deleted."""
    out = tmp_path / "s"
    argv, folder, rec = _one_variant_sweep(out)
    (folder / "variant.json").write_text(json.dumps({**rec, "hash": "stale"}))
    assert cosim(argv) == 0
    (row,) = _rows(out)
    assert row["reused"]
    # the folder now holds a completed run of another scenario (its stored scenario differs)
    text = (folder / "scenario.toml").read_text()
    (folder / "scenario.toml").write_text(text.replace("name = \"paper-caisson\"",
                                                       "name = \"another\"", 1))
    mcap = (folder / "run.mcap").read_bytes()
    assert cosim(argv) == 0
    (row,) = _rows(out)
    assert row["status"] == "completed" and not row["reused"]
    aside = folder.with_name(folder.name + ".replaced-1")
    assert (aside / "run.mcap").read_bytes() == mcap
    assert "another" in (aside / "scenario.toml").read_text()


def test_an_auto_openfoam_variant_reserves_the_ranks_its_run_starts(monkeypatch):
    """fluid.processes = "auto" starts one rank per core with at least 8,000 cells each
    (openfoam/parallel.py); the sweep reserves that many, from the mesh's estimated cells
    (the paper scene: about 24,000 coarse, 46,000 medium; meshed 22,932 and 43,529)."""
    from orchestrator.studies.sweep import fluid_cores
    from services.fluid.models.openfoam import parallel
    from services.scene.builder import load_scene

    auto = ['fluid.model="openfoam"', 'fluid.processes="auto"']
    for n_cores, resolution, expected in ((2, "coarse", 2), (4, "medium", 4), (8, "medium", 5)):
        monkeypatch.setattr(parallel, "cores", lambda n=n_cores: n)
        scene = load_scene(SCENARIO, [*auto, f'fluid.resolution="{resolution}"'])
        assert fluid_cores(scene) == ("openfoam", expected), (n_cores, resolution)


def test_the_old_fluid_np_key_names_its_successor():
    """np = 1, the old default that resolved scenarios of earlier runs carry, still loads (and
    is not written again); any other value names fluid.processes."""
    from services.scene.builder import load_scene
    from services.scene.errors import ScenarioError
    from services.scene.load import scenario_to_toml

    assert "np =" not in scenario_to_toml(load_scene(SCENARIO, ["fluid.np=1"]).scenario)

    with pytest.raises(ScenarioError, match=r"\[fluid\.np\] got 2; expected .*fluid\.processes"):
        load_scene(SCENARIO, ["fluid.np=2"])


@pytest.mark.slow
def test_dask_client_unpickles_nothing_a_worker_sends(tmp_path):
    """A worker (or anything posing as one) that answers with a pickle gets it refused, not
    run: the sweep's Dask client deserialises msgpack only. The reply here would create a
    file when unpickled; it is never created, and the future never completes with it. A
    plain reply still arrives."""
    distributed = pytest.importorskip("distributed")
    from orchestrator.studies.sweep import dask_pool

    marker = tmp_path / "unpickled"

    def plain(x):
        return {"x": x, "list": [1.5, "s"], "none": None}

    def hostile(path):
        class Payload:
            def __reduce__(self):
                return (open, (path, "w"))
        return Payload()

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        pool = dask_pool(cluster.scheduler_address, 1)
        try:
            assert pool.executor.submit(plain, 3).result(timeout=60) == plain(3)
            future = pool.executor.submit(hostile, str(marker))
            with pytest.raises(TimeoutError):
                future.result(timeout=10)
            assert not marker.exists()
        finally:
            pool.close()
