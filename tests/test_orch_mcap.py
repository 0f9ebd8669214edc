"""The MCAP logger: the background writer process and the in-process encoder write the same
messages; a writer whose orchestrator vanishes still finishes a readable file."""

from __future__ import annotations

import json

from mcap.reader import make_reader

from orchestrator.observers.base import RunInfo
from orchestrator.observers.mcap_encode import scene_message
from orchestrator.observers.mcap_log import McapLogger
from orchestrator.observers.mcap_writer import WriterProcess, pack_record
from orchestrator.readback import read_run
from orchestrator.runner import run_coupled
from orchestrator.testing import ToyFluid, ToySolid, check_run_log
from services.scene import load_scene


def _messages(path):
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, json.loads(m.data))
                for _s, c, m in make_reader(f).iter_messages(log_time_order=True)
                if c.topic != "/run/status"]


class Keep:
    def start(self, info: RunInfo) -> None:
        self.info, self.recs = info, []

    def window(self, rec) -> None:
        self.recs.append(rec)

    def finish(self, status) -> None:
        pass


def test_background_and_inprocess_logs_are_identical(tmp_path) -> None:
    scene = load_scene("scenarios/paper-caisson.toml", ["coupling.duration_s=0.1"])
    keep = Keep()
    run_coupled(scene, ToyFluid(), ToySolid(), [keep])
    paths = []
    for bg in (True, False):
        path = tmp_path / f"bg{bg}.mcap"
        log = McapLogger(path, background=bg)
        log.start(keep.info)
        for rec in keep.recs:
            log.window(rec)
        from orchestrator.observers.base import RunStatus

        log.finish(RunStatus("completed", len(keep.recs)))
        check_run_log(path)
        paths.append(path)
    a, b = (_messages(p) for p in paths)
    assert len(a) == 2 + 6 * 10
    assert a == b


def test_writer_finishes_the_file_when_the_orchestrator_vanishes(tmp_path) -> None:
    scene = load_scene("scenarios/paper-caisson.toml", ["coupling.duration_s=0.05"])
    keep = Keep()
    run_coupled(scene, ToyFluid(), ToySolid(), [keep])
    path = tmp_path / "crash.mcap"
    w = WriterProcess(path, 1)
    w.wait_ready()
    w.send(("scene", scene_message(keep.info)))
    for rec in keep.recs[:3]:
        w.send(("window", pack_record(rec)))
    w.flush()  # what the orchestrator had handed over before it died (batched, <= 0.25 s)
    w.proc.stdin.close()  # as if the orchestrator died: no "finish" frame
    assert w.proc.wait(30) == 0
    counts = check_run_log(path)
    assert counts["/dda/pose"] == 3
    st = read_run(path).status
    assert st["status"] == "failed" and "without finishing" in st["message"]


class _Touch:
    """Unpickling this creates a file: the marker of a writer that runs what it is sent."""

    def __init__(self, path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_writer_runs_nothing_it_is_sent(tmp_path) -> None:
    """The writer's frames are msgpack: a pickled frame (whose loads would open a file) is
    refused without running, and the writer leaves no log behind for a run that never
    started."""
    import pickle

    from orchestrator.observers.mcap_writer import HEADER

    path, marker = tmp_path / "evil.mcap", tmp_path / "ran"
    w = WriterProcess(path, 1)
    w.wait_ready()
    body = pickle.dumps(("scene", _Touch(marker)))
    w.proc.stdin.write(HEADER.pack(len(body)) + body)
    w.proc.stdin.close()
    assert w.proc.wait(30) == 2
    assert not marker.exists()
    assert list(tmp_path.iterdir()) == []  # no log, no .partial


def _to_foxglove(obj, cls):
    """Rebuild a JSON SceneUpdate with foxglove-sdk's own classes: an unknown field name or a
    wrong type raises, so this checks the JSON against Foxglove's schema."""
    import foxglove.messages as fm

    nested = {
        "SceneUpdate": {"deletions": "SceneEntityDeletion", "entities": "SceneEntity"},
        "SceneEntity": {"timestamp": "Timestamp", "lifetime": "Duration",
                        "metadata": "KeyValuePair", "lines": "LinePrimitive"},
        "LinePrimitive": {"pose": "Pose", "points": "Point3", "color": "Color",
                          "colors": "Color"},
        "Pose": {"position": "Vector3", "orientation": "Quaternion"},
    }
    kw = {}
    for key, val in obj.items():
        sub = nested.get(cls, {}).get(key)
        if cls == "LinePrimitive" and key == "type":
            val = {t.value: t for t in (fm.LinePrimitiveLineType.LineStrip,
                                        fm.LinePrimitiveLineType.LineLoop,
                                        fm.LinePrimitiveLineType.LineList)}[val]
        elif isinstance(val, list) and sub:
            val = [_to_foxglove(v, sub) for v in val]
        elif isinstance(val, dict) and sub:
            val = _to_foxglove(val, sub)
        elif isinstance(val, list) and val:
            raise AssertionError(f"{cls}.{key}: unexpected non-empty list")
        kw[key] = val
    return getattr(fm, cls)(**kw)


def test_block_scene_is_a_foxglove_scene_update(tmp_path) -> None:
    scene = load_scene("scenarios/paper-caisson.toml", ["coupling.duration_s=0.03"])
    path = tmp_path / "run.mcap"
    run_coupled(scene, ToyFluid(), ToySolid(), [McapLogger(path)])
    msgs = [(t, m) for t, _lt, m in _messages(path) if t in ("/dda/blocks", "/scene/geometry")]
    assert [t for t, _ in msgs] == ["/scene/geometry"] + ["/dda/blocks"] * 3
    for _t, m in msgs:
        upd = _to_foxglove(m, "SceneUpdate")
        assert len(upd.encode()) > 0
    ids = {e["id"] for e in msgs[1][1]["entities"]}
    assert ids == {b.name for b in scene.blocks if not b.fixed}
    # the section is drawn upright: scene y goes to Foxglove's z
    cais = next(e for e in msgs[1][1]["entities"] if e["id"] == "caisson")
    zs = [p["z"] for p in cais["lines"][0]["points"]]
    assert abs(max(zs) - scene.wall.y_top) < 1e-9
