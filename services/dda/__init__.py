"""DDA solid unit: Shi's (1992) Discontinuous Deformation Analysis, paper section 2.2.

Modules, one concern each:
- geometry: exact polygon integrals (area, centroid, second moments) by Green's theorem;
- blocks: the submatrices of Eq. 10-16 (T, mass, elastic stiffness, loads), vertex update;
- contact: broad phase (sort and sweep) and vertex-edge / vertex-vertex narrow phase;
- joints: contact identity from step to step (per block pair and contact point), the
  open-close rules, bonds and the extended Mohr-Coulomb criterion with tension cut-off;
- assembly: the block-sparse global system of Eq. 19-20 (dense LU, PCG or BiCGSTAB);
- solver: open-close iteration, Newmark update (Eq. 17-18), impacts, bonding, step
  control, save/restore;
- loads: probe pressures -> vertex forces (Eq. 22-23), hydrostatic pressure;
- unit: DdaUnit behind the Unit contract; cli: `cosim dda`; testing: small case builders.

Bonds model concrete placed between armour units (section 4.3): with contact.cohesion_Pa or
contact.tensile_strength_Pa above zero, every contact closer than contact.bond_distance_m
between the blocks contact.bonded_joints names ("armour": unit-unit and unit-ground joints,
the default; "all"; or a list of "blockA/blockB") is bonded at the start of the run, after
the settling. A bonded joint holds tension up to sigma_t l and shear up to C l + N tan(phi)
(N negative in tension); once broken it has friction only. Unbonded joints never have
cohesion.
"""

import hashlib
from pathlib import Path


def _drop_stale_numba_cache() -> None:
    """numba's cache (cache=True) is checked against each function's own source file only:
    a kernel in one module that calls a jitted function of another keeps its old machine
    code when only the callee changed. So the cache files of this package are dropped
    whenever any of its modules with jitted code differs from the ones they were compiled
    from (a hash kept beside them)."""
    here = Path(__file__).resolve().parent
    sources = [p.read_bytes() for p in sorted(here.glob("*.py"))]
    digest = hashlib.sha1(b"".join(s for s in sources if b"nb.njit" in s))
    cache = here / "__pycache__"
    stamp = cache / "numba-sources.sha1"
    try:
        if stamp.is_file() and stamp.read_text() == digest.hexdigest():
            return
        for f in cache.glob("*.nb[ic]"):
            f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:  # a read-only install: numba falls back as it does
        pass


_drop_stale_numba_cache()
