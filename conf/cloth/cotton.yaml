# A thin plain-woven cotton cloth (a dish cloth or a shirt's fabric) on the same table: a
# second real fabric, lighter and limper than the towel (same sources as towel.yaml).
name: cotton
size_m: 0.35
# Common woven fabrics: 0.13-0.35 kg/m2; the Real2Sim study's t-shirt 0.155, shirt 0.136
# (ruyingdong/Real2Sim-Study, Physnet/density_stiffness.csv).
areal_density_kg_m2: 0.15
# A shirting cotton: 0.3-0.5 mm.
thickness_m: 0.0004
# Woven cotton on melamine: a little above the towel's (less pile to roll on): 0.25-0.35.
friction_table: 0.3
# Cotton on cotton: 0.7-1.1; plain weave, smooth faces: the low end.
friction_cloth: 0.7
# Fabric on silicone rubber: 0.9-1.3.
friction_finger: 1.1
# Cotton textile on human skin, static: 0.31-0.90 across body regions (Temel, Johnson and Lloyd,
# Tribology Letters 70, 2022): 0.6, mid-range (the operator's palm, step 3).
friction_skin: 0.6
# Cantilever bending length of cotton shirting: 1.5-2.5 cm.
bending_length_m: 0.02
# Bending hysteresis: the KES-FB2 moment loop's width over the rigidity, 2HB / B. Woven
# cottons measure ~0.5-1.5 1/cm (e.g. B ~0.1 gf cm2/cm with 2HB ~0.1 gf cm/cm): friction
# between the yarns (Lahey and Heppler, J. Appl. Mech. 2004) is what keeps a cotton cloth's wrinkles
# once the hand has gone. 0.8 1/cm; not measured on this cloth.
bending_hysteresis_per_m: 80.0
# Plastic set at creases: crease recovery of untreated woven cotton, AATCC 66 / ISO 2313,
# roughly 40-90 deg out of 180 (see towel.yaml). 120 1/m: the lowest round value above Peirce's
# cantilever at 2c = 4 cm (2 / c = 100 1/m), which must not yield; its crease recovery on this
# cloth is not measured yet (the towel's 85 1/m recovers 83 deg on a 10 mm grid).
bending_yield_curvature_per_m: 120.0
# KES-FB1 EMT of woven cotton: 3-5 % at 500 gf/cm: 490 N/m / 0.04.
stretch_stiffness_n_per_m: 12000.0
# KES-FB1 shear rigidity G ~1 gf/(cm deg) for cotton shirting, x 56.2 to N/(m rad).
shear_stiffness_n_per_m: 56.0
