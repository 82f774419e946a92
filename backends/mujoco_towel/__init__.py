"""A MuJoCo 4.0 flex towel as a referee for the towel's behaviour checks (issue 36 item 3).

Not a workcell backend (no SPEC): an engine the checks in tests/backends/test_referee.py run on,
so that the Warp towel's figures can be compared with a solver that is not ours. `model` builds
the MJCF from flatten.cloth.ClothSpec (areal density, bending length, friction coefficients);
`checks` runs the experiments (Peirce's cantilever, the pressed drag, the finger's slip, a ruck
released, a flipped corner dragged from above). Nothing under flatten/ imports this package.
"""
