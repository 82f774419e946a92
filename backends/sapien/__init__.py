"""SAPIEN 3 workcell: rigid scene, Panda + finger arm, eye-in-hand camera, Warp cloth."""

from backends.spec import BackendSpec

SPEC = BackendSpec(
    name="sapien",
    summary="SAPIEN 3 (PhysX arm, lavapipe or GPU rendering) with the Warp cloth",
    simulated=True,
    config="backends.sapien.config:SapienConfig",
    workcell="backends.sapien.workcell:make_sapien_workcell",
    bench="backends.sapien.bench:bench_sapien",
)
