"""Heap check of a pythonfmu FMU's process exit under valgrind (memcheck), without and with
the slave's exit hook (fmus.slave_base.release_at_exit).

pythonfmu 0.7.0's native library releases its static std::shared_ptr<PyState> a second time
at exit (its ELF destructor runs after exit() has destroyed the shared_ptr): a write into a
freed heap chunk, which glibc sometimes reports later as "corrupted double-linked list". The
abort itself is rare and depends on the heap's history; valgrind sees the invalid access in
every run. Each case is a minimal pythonfmu slave (one output) run by fmpy.simulate_fmu in a
fresh process; the count is of valgrind errors whose stack names finalizePythonInterpreter.
Prints the counts and writes bench/results/fmu_exit_heap.json. Needs valgrind (Debian
package); about two minutes per case on an idle core.

    .venv/bin/python bench/fmu_exit_heap.py
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real
{imports}

class ExitCheck(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        {hook}

    def do_step(self, t, dt):
        self.x += dt
        return True
'''

RUN = """
    import sys
    from fmpy import simulate_fmu
    simulate_fmu(sys.argv[1], stop_time=0.05, output_interval=0.01)
"""


def build(tmp: Path, hooked: bool) -> Path:
    """The minimal FMU, with or without the exit hook (then it carries fmus/ and services/)."""
    out = tmp / ("hooked" if hooked else "plain")
    out.mkdir()
    script = out / "exit_check.py"
    script.write_text(SLAVE.format(
        imports="from fmus.slave_base import release_at_exit" if hooked else "",
        hook="release_at_exit(self.resources) if self.resources else None" if hooked else ""))
    extra = [str(ROOT / "fmus"), str(ROOT / "services")] if hooked else []
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d",
                    str(out), *extra], check=True, capture_output=True, timeout=300)
    return out / "ExitCheck.fmu"


def valgrind_errors(fmu: Path, log: Path) -> dict:
    """Run the FMU under memcheck; count the errors at finalizePythonInterpreter."""
    env = {"PYTHONMALLOC": "malloc", "PATH": "/usr/bin:/bin"}
    proc = subprocess.run(["valgrind", "--error-limit=no", "--num-callers=25",
                           f"--log-file={log}", sys.executable, "-c", textwrap.dedent(RUN),
                           str(fmu)], capture_output=True, text=True, timeout=1800, env=env,
                          cwd=fmu.parent)
    blocks = re.split(r"\n==\d+== \n", log.read_text())
    hits = [b for b in blocks if "finalizePythonInterpreter" in b]
    return {"returncode": proc.returncode, "errors_at_finalizePythonInterpreter": len(hits),
            "freed_block": next((m.group(0) for b in hits for m in
                                 [re.search(r"inside a block of size \d+ free'd", b)] if m),
                                None)}


def main() -> int:
    if shutil.which("valgrind") is None:
        print("valgrind not found (apt-get install valgrind): no measurement made")
        return 0
    results = {}
    with tempfile.TemporaryDirectory(prefix="fmu_exit_heap_") as tmp:
        for hooked in (False, True):
            name = "with release_at_exit" if hooked else "pythonfmu 0.7.0 alone"
            fmu = build(Path(tmp), hooked)
            results[name] = valgrind_errors(fmu, Path(tmp) / f"vg_{hooked}.log")
            print(f"{name}: {results[name]}")
    out = ROOT / "bench/results/fmu_exit_heap.json"
    out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
