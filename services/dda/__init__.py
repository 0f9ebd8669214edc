"""DDA solid unit: Shi's (1992) Discontinuous Deformation Analysis, paper section 2.2.

Modules, one concern each:
- geometry: exact polygon integrals (area, centroid, second moments) by Green's theorem;
- blocks: the submatrices of Eq. 10-16 (T, mass, elastic stiffness, loads), vertex update;
- contact: broad phase (sort and sweep) and vertex-edge / vertex-vertex narrow phase;
- assembly: the block-sparse global system of Eq. 19-20 (dense LU, PCG or BiCGSTAB);
- solver: open-close iteration, Mohr-Coulomb with cohesion and tension cut-off, Newmark
  update (Eq. 17-18), step control, save/restore;
- loads: probe pressures -> vertex forces (Eq. 22-23), hydrostatic pressure;
- unit: DdaUnit behind the Unit contract; cli: `cosim dda`; testing: small case builders.
"""
