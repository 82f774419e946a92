"""The pybullet workcell: PyBullet 3.2.7 (Bullet's arm, TinyRenderer) with Bullet's mass-spring cloth."""

from backends.spec import BackendSpec

SPEC = BackendSpec(
    name="pybullet",
    summary="PyBullet 3.2.7 (Bullet's arm, TinyRenderer) with Bullet's mass-spring cloth",
    simulated=True,
    config="backends.pybullet.config:PyBulletConfig",
    workcell="backends.pybullet.workcell:make_pybullet_workcell",
    bench="backends.pybullet.bench:bench_pybullet",
)
