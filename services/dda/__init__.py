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
