"""A square XPBD cloth written directly in NVIDIA Warp: the SAPIEN workcell's cloth, and an
engine of its own (nothing here imports SAPIEN).

Why not `newton` (the maintained engine on Warp)?  Measured here (2-core CPU, Warp 1.19,
newton 1.8.0, 40x40 `add_cloth_grid` + ground plane, 10 substeps at 60 Hz): `SolverXPBD`
took 1.9 s wall per simulated second (1.3-1.5 s replaying a CPU graph), `SolverVBD` ~32 s,
against a budget of ~0.4 s (a trial is <= 20 press-and-drag steps of ~5 s simulated in
90 s wall).  Newton also has no pinch rule and no way to grip only the top layer of a fold.
So this module holds a few focused kernels instead: distance constraints (stretch, shear,
skip-one bending), table / ball / layer contact with Coulomb friction (layers pass their weight
down to the table), the pinch rule with the grip and the layers it moves set by Coulomb on the
pressed stack (the finger's friction against the cloth-cloth and cloth-table coefficients),
kinematic handles and long-range attachments; ~0.25 s wall per simulated second here at
1200 substeps/s (see `bench_cloth`). Its physical parameters come from the cloth's
`ClothSpec` (flatten/cloth.py) through `ClothParams.from_spec`.

Conventions: metres, seconds, z up, the table is the plane z = table_z.

Modules: `params` (ClothParams, its mapping from the physical ClothSpec, and the Finger that
drives a step; no Warp import, so a config is checked without starting Warp), `grid` (the
grid's rest state, masses and constraints, numpy only), `kernels` and `constraints` (one
substep's Warp kernels: contact, pinch and friction; the cloth's own forces), `device`
(starting Warp), `cloth` (WarpCloth: the state, stepping by captured graphs, the operator's
hands, health), `cantilever` and `bench`.
"""
