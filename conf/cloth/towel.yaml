# A cotton terry hand towel on a laminate (melamine) lab table: the default cloth of every
# simulated workcell (flatten/cloth.py ClothSpec). Physical units; each value says where it
# comes from. Each engine derives its own parameters from these (ClothParams.from_spec in
# backends/warp_cloth/params.py, BulletClothParams.from_spec in backends/pybullet/cloth_params.py).
name: towel
# The workcell's square cloth (the paper does not give its towel's size; 0.35 m lies well
# inside the arm's reach from the observe pose and the camera's 0.69 m view).
size_m: 0.35
# Terry towels are sold by areal weight: 300-600 g/m2 (light to heavy; "GSM" on the label).
# 400 g/m2 is a mid-weight hand towel: 0.049 kg and 0.48 N at 0.35 m x 0.35 m.
areal_density_kg_m2: 0.40
# Terry pile: 2-4 mm under no load.
thickness_m: 0.003
# Static friction, towel on a melamine table: 0.24-0.28 (Petrik et al. 2016, the lead in
# shared/DESIGN.md; the paper itself was not in our stored sources, so this value is
# carried over, not re-read). On a rough tablecloth it is ~1.2: cloth=towel friction_table=1.2.
friction_table: 0.26
# Cotton on cotton: 0.7-1.1 static (the lead in shared/DESIGN.md, carried over, not re-read);
# terry pile interlocks, so 0.8 in the lower half of that range is conservative.
friction_cloth: 0.8
# Fabric on silicone rubber: 0.9-1.3 (the fingertip is a rubber ball, data/finger/).
friction_finger: 1.1
# Cotton textile on human skin, static: 0.31 (dorsal forearm) to 0.90 (chest), measured with a
# portable device on six body regions (Temel, Johnson and Lloyd, Tribology Letters 70, 2022);
# the palm is not among them: 0.6, mid-range. It decides when an operator's palm slides over
# the towel instead of holding it (step 3's gestures).
friction_skin: 0.6
# Cantilever bending length (Peirce 1930; ASTM D1388): ~2.5-4 cm for terry towels,
# 1.5-2.5 cm for cotton shirting. Flexural rigidity G = w c^3 = 1.06e-4 N m here.
bending_length_m: 0.03
# Bending hysteresis: the KES-FB2 moment loop's width over the rigidity, 2HB / B. Woven
# cottons measure ~0.5-1.5 1/cm (e.g. B ~0.1 gf cm2/cm with 2HB ~0.1 gf cm/cm): friction
# between the yarns (Lahey and Heppler, J. Appl. Mech. 2004) is what keeps a towel's wrinkles
# once the hand has gone. 0.8 1/cm; not measured on this cloth.
bending_hysteresis_per_m: 80.0
# Plastic set at creases (bending="hinges"): the curvature beyond which a bend's rest state
# follows it (perfect plasticity, as ARCSim's yield_curv and MuJoCo's flex `yield`), in 1/m so
# that it means the same on any grid. From the crease-recovery test (AATCC 66 / ISO 2313: a
# strip folded under 500 g for 5 min, released, the angle it recovers to out of 180): untreated
# woven cotton recovers roughly 40-90 deg, resin-finished more. No terry towel measurement was
# found: woven cotton is the nearest measured class. 85 1/m recovers 83 deg on a 10 mm grid
# (54 deg on a 5 mm one, at 1/2400 s: tests/backends/test_towel_plastic.py), inside that range, and
# stays above the 67 1/m of Peirce's 6 cm cantilever (2 / c), which must not yield.
bending_yield_curvature_per_m: 85.0
# Stretch and shear: typical Kawabata (KES-FB1) figures for the class of fabric, not a
# measurement of one towel. Tension per width per unit strain: 4.9 N/cm over the KES-FB1 extension EMT at 500 gf/cm;
# terry EMT ~10 % (loops straighten), woven cotton 3-5 %: 490 N/m / 0.10.
stretch_stiffness_n_per_m: 4900.0
# In-plane shear rigidity: KES-FB1 G ~1.5 gf/(cm deg) for terry (0.5-3 for cotton fabrics),
# x 56.2 to N/(m rad).
shear_stiffness_n_per_m: 85.0
