"""The proxy FMU's msgpack layer (fmus/proxy/src/wire.c on Debian's msgpack-c) against the
project's Python codec (services/protocol/codec.py), byte for byte.

Reference: codec.encode is what the services send and accept. A small C program built from
wire.c with the proxy's own compiler flags decodes a reply the codec encoded (arrays of each
dtype the proxy reads, bin, str of each length class, a nested contacts map) and writes a
request from what it read; that request must equal codec.encode of the same request exactly,
and malformed frames must be refused. Also: the build names what is missing when the FMI
headers (from the installed fmpy) are not there.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from services.protocol.codec import decode, encode

pytestmark = pytest.mark.skipif(
    subprocess.run(["sh", "-c", "command -v cc"], capture_output=True).returncode != 0,
    reason="no C compiler")

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "wire.h"

static char *slurp(const char *path, size_t *n) {
    FILE *f = fopen(path, "rb");
    if (!f) exit(10);
    fseek(f, 0, SEEK_END);
    *n = (size_t)ftell(f);
    rewind(f);
    char *b = malloc(*n + 1);
    if (fread(b, 1, *n, f) != *n) exit(11);
    fclose(f);
    return b;
}

/* msgpack-c alone: one whole value and nothing after it */
static int msgpack_c_reads(const char *data, size_t n) {
    msgpack_unpacked u;
    size_t off = 0;
    msgpack_unpacked_init(&u);
    int ok = msgpack_unpack_next(&u, data, n, &off) == MSGPACK_UNPACK_SUCCESS && off == n;
    msgpack_unpacked_destroy(&u);
    return ok;
}

/* argv: reply file, request file to write; prints why a reply was refused.
 * argv: frame file, "check": prints wire_check and msgpack-c's own verdict on every prefix
 * of the frame up to 4096 bytes from either end ("<whole frame accepted> <mismatches>").
 * argv: frame file, "parse": wire_parse's verdict and the process's peak virtual memory. */
int main(int argc, char **argv) {
    size_t n;
    char *data = slurp(argv[1], &n);
    if (argc > 2 && !strcmp(argv[2], "parse")) {  /* wire_parse's verdict, peak memory */
        msgpack_unpacked u;
        int ok = wire_parse(&u, data, n);
        if (ok) msgpack_unpacked_destroy(&u);
        char line[256];
        long peak_kb = -1;
        FILE *st = fopen("/proc/self/status", "r");
        while (st && fgets(line, sizeof line, st))
            if (!strncmp(line, "VmPeak:", 7)) peak_kb = atol(line + 7);
        if (st) fclose(st);
        printf("%d %ld\n", ok, peak_kb);
        return 0;
    }
    if (argc > 2 && !strcmp(argv[2], "check")) {
        size_t mismatches = 0;
        for (size_t k = 0; k < n; k++)  /* the first and the last 4096 prefixes */
            if (k < 4096 || n - k <= 4096)
                mismatches += wire_check(data, k) != msgpack_c_reads(data, k);
        printf("%d %zu\n", wire_check(data, n) && msgpack_c_reads(data, n), mismatches);
        return 0;
    }
    msgpack_unpacked doc;
    if (!wire_parse(&doc, data, n)) { puts("unparsable"); return 2; }
    const msgpack_object *r = &doc.data, *out = map_get(r, "outputs");
    static const char *names[] = {"pose", "count", "small"};
    static const size_t counts[] = {6, 4, 3};
    static const int64_t dims[3][2] = {{2, 3}, {4, 0}, {3, 0}};
    double vals[3][6];
    char why[256];
    int ok = 0;
    span_t lease, text, state;
    if (!obj_bool(map_get(r, "ok"), &ok) || !ok) { puts("not ok"); return 2; }
    for (int i = 0; i < 3; i++)
        if (!obj_nd(map_get(out, names[i]), vals[i], counts[i], why, sizeof why)) {
            printf("%s: %s\n", names[i], why);
            return 2;
        }
    if (!obj_str(map_get(r, "lease"), &lease) || !obj_str(map_get(r, "text"), &text) ||
        !obj_bin(map_get(r, "state"), &state) || !obj_is_map(map_get(r, "contacts"))) {
        puts("fields");
        return 2;
    }
    size_t cn = 0;
    char *contacts = obj_encode(map_get(r, "contacts"), &cn);
    wbuf_t w;
    wbuf_init(&w);
    wbuf_map(&w, 8);
    wbuf_str(&w, "op"); wbuf_str(&w, "step");
    wbuf_str(&w, "lease"); wbuf_strn(&w, lease.p, lease.n);
    wbuf_str(&w, "t"); wbuf_double(&w, 0.25);
    wbuf_str(&w, "dt"); wbuf_double(&w, 0.01);
    wbuf_str(&w, "inputs"); wbuf_map(&w, 3);
    for (int i = 0; i < 3; i++) {
        wbuf_str(&w, names[i]);
        wbuf_nd(&w, vals[i], i == 0 ? 2 : 1, dims[i]);
    }
    wbuf_str(&w, "state"); wbuf_bin(&w, state.p, state.n);
    wbuf_str(&w, "text"); wbuf_strn(&w, text.p, text.n);
    wbuf_str(&w, "contacts"); wbuf_raw(&w, contacts, cn);
    if (w.failed) return 3;
    FILE *f = fopen(argv[2], "wb");
    fwrite(w.buf.data, 1, w.buf.size, f);
    fclose(f);
    wbuf_free(&w);
    free(contacts);
    msgpack_unpacked_destroy(&doc);
    free(data);
    puts("ok");
    return 0;
}
"""


@pytest.fixture(scope="module")
def harness(tmp_path_factory) -> Path:
    from fmus.proxy.build import HERE, compile_command

    d = tmp_path_factory.mktemp("wire")
    (d / "harness.c").write_text(HARNESS)
    exe = d / "harness"
    proc = subprocess.run(compile_command(exe, [d / "harness.c", HERE / "src" / "wire.c"],
                                          shared=False), capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe


def _reply() -> dict:
    rng = np.random.default_rng(7)
    contacts = {
        "points": rng.normal(size=(5, 2)), "blocks": np.arange(10, dtype="<i8").reshape(5, 2),
        "normal_force": rng.normal(size=5) * 1e5, "state": np.array([0, 1, 2], "<i4"),
        "flags": np.array([1, 0, 1], "|u1"), "open": np.array([True, False]),
        "scalars": [1.5, -1, -200, -40000, -(2**40), 200, 70000, 2**33, None, True, False],
        "names": ["x" * 5, "y" * 40, "z" * 300, "é"], "empty": {}, "nested": {"a": {"b": [[]]}},
        "raw": bytes(range(256)) * 2,
    }
    return {"ok": True, "lease": "L" * 40, "text": "s" * 70000,
            "state": bytes(rng.integers(0, 256, 300, dtype=np.uint8)),
            "outputs": {"pose": rng.normal(size=(2, 3)),
                        "count": np.array([-3, 0, 2**40, 7], "<i8"),
                        "small": np.array([-5, 6, 2**30], "<i4")},
            "contacts": contacts}


def _run(harness: Path, tmp_path: Path, payload: bytes) -> tuple[int, str, Path]:
    src, dst = tmp_path / "reply.bin", tmp_path / "request.bin"
    src.write_bytes(payload)
    proc = subprocess.run([str(harness), str(src), str(dst)], capture_output=True, text=True,
                          timeout=60)
    return proc.returncode, proc.stdout.strip(), dst


def test_wire_c_reads_and_writes_the_codecs_bytes(harness, tmp_path) -> None:
    reply = _reply()
    rc, out, dst = _run(harness, tmp_path, encode(reply))
    assert rc == 0, out
    o = reply["outputs"]
    expected = encode({
        "op": "step", "lease": reply["lease"], "t": 0.25, "dt": 0.01,
        "inputs": {k: np.asarray(o[k], "<f8") for k in ("pose", "count", "small")},
        "state": reply["state"], "text": reply["text"], "contacts": reply["contacts"]})
    got = dst.read_bytes()
    assert got == expected
    back = decode(got)
    assert np.array_equal(back["inputs"]["pose"], o["pose"])
    assert back["inputs"]["count"][2] == 2.0**40


@pytest.mark.parametrize("damage, message", [
    (lambda b: b[:-1], "unparsable"),                       # truncated frame
    (lambda b: b + b"\xc0", "unparsable"),                  # trailing bytes
    (lambda b: b"\x91" * 40 + b"\xc0", "unparsable"),       # nested deeper than msgpack-c's 32
])
def test_wire_c_refuses_malformed_frames(harness, tmp_path, damage, message) -> None:
    rc, out, _ = _run(harness, tmp_path, damage(encode(_reply())))
    assert rc == 2 and out == message


def _check(harness: Path, tmp_path: Path, payload: bytes) -> tuple[int, int]:
    src = tmp_path / "frame.bin"
    src.write_bytes(payload)
    proc = subprocess.run([str(harness), str(src), "check"], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    whole, mismatches = proc.stdout.split()
    return int(whole), int(mismatches)


def test_wire_check_agrees_with_msgpack_c_on_every_prefix(harness, tmp_path) -> None:
    """wire_check (the size guard before msgpack-c) accepts what msgpack-c reads, every
    msgpack type included (ext and fixext too, which the codec never writes), and refuses
    each truncation of it, as msgpack-c does."""
    import msgpack

    exts = [msgpack.ExtType(5, b"e" * n) for n in (1, 2, 4, 8, 16, 3, 300, 70000)]
    f32 = msgpack.packb(1.5, use_single_float=True)
    big = {"m": {i: i for i in range(70000)}, "a": list(range(70000)), "s": "q" * 70000}
    frames = [encode(_reply()), encode(_reply()["contacts"]), msgpack.packb(exts),
              b"\x92" + f32 + msgpack.packb(big), msgpack.packb(exts[::-1])]
    for frame in frames:
        assert _check(harness, tmp_path, frame) == (1, 0)


@pytest.mark.parametrize("frame", [
    b"\xdd\x10\x00\x00\x00" + b"\xc0" * 8,       # an array of 2^28 values in 13 bytes
    b"\xdf\x01\x00\x00\x00" + b"\xc0" * 300,     # a map of 2^24 pairs
    b"\x92\x90\xdc\xff\xff" + b"\x90" * 200,     # a nested count beyond the frame
    b"\xc6\x7f\xff\xff\xff\x00",                 # a bin of 2 GiB in 6 bytes
    b"\xdb\x00\x01\x00\x00" + b"s" * 100,         # a str longer than the frame
    b"\xc1",                                          # the never-used type byte
], ids=["array32", "map32", "nested", "bin32", "str32", "c1"])
def test_wire_check_refuses_counts_and_lengths_beyond_the_frame(harness, tmp_path,
                                                                frame) -> None:
    """msgpack-c allocates an array's or map's objects as soon as it reads their count: the
    guard refuses any count or length the frame's remaining bytes cannot hold, first."""
    assert _check(harness, tmp_path, frame) == (0, 0)
    rc, out, _ = _run(harness, tmp_path, frame)
    assert (rc, out) == (2, "unparsable")
    # refused before msgpack-c reserved anything for the announced values (2^28 objects
    # are 6 GiB): the harness's whole address space stays that of a small program
    src = tmp_path / "frame.bin"
    src.write_bytes(frame)
    proc = subprocess.run([str(harness), str(src), "parse"], capture_output=True, text=True,
                          timeout=60)
    ok, peak_kb = map(int, proc.stdout.split())
    assert ok == 0 and 0 < peak_kb < 256 * 1024, proc.stdout


def test_wire_c_refuses_inconsistent_arrays(harness, tmp_path) -> None:
    reply = _reply()
    good = encode(reply["outputs"]["pose"])
    cases = {
        "pose: 12 values, expected 6": {"__nd__": True, "dtype": "<f8", "shape": [2, 6],
                                        "data": bytes(96)},
        "pose: 40 data bytes for 6 values of 8 bytes": {"__nd__": True, "dtype": "<f8",
                                                        "shape": [2, 3], "data": bytes(40)},
        "pose: dtype '>f8' (expected <f8, <i8 or <i4)": {"__nd__": True, "dtype": ">f8",
                                                         "shape": [2, 3], "data": bytes(48)},
        "pose: malformed array (keys __nd__, dtype, shape, data)": {
            "__nd__": True, "dtype": "<f8", "shape": [2, 3], "data": bytes(48), "x": 1},
        "pose: not an array": [1, 2, 3, 4, 5, 6],
    }
    assert decode(good).shape == (2, 3)
    for message, bad in cases.items():
        reply["outputs"]["pose"] = bad
        rc, out, _ = _run(harness, tmp_path, encode(reply))
        assert (rc, out) == (2, message)


def test_missing_fmi_headers_are_a_clear_build_error(monkeypatch, tmp_path) -> None:
    from importlib.machinery import ModuleSpec

    from fmus.proxy import build

    monkeypatch.setattr(build.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(build.ProxyBuildError, match="fmpy is not installed"):
        build.fmi2_include_dir()
    spec = ModuleSpec("fmpy", None, origin=str(tmp_path / "fmpy" / "__init__.py"))
    monkeypatch.setattr(build.importlib.util, "find_spec", lambda name: spec)
    with pytest.raises(build.ProxyBuildError, match=r"has no fmi2Functions\.h, "):
        build.fmi2_include_dir()


def test_without_a_static_msgpack_c_the_proxy_links_the_shared_one(monkeypatch,
                                                                   tmp_path) -> None:
    """A machine without Debian's libmsgpackc.a (emulated: the static link made to fail)
    still builds the proxy, against libmsgpackc.so.2, and says so."""
    from fmus.proxy import build

    monkeypatch.setattr(build, "MSGPACK_STATIC", ["-l:libmsgpackc-not-here.a"])
    so = tmp_path / "proxy.so"
    assert build.compile_binary(so) is False
    assert b"libmsgpackc.so.2" in so.read_bytes()
