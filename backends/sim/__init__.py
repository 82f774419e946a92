"""What the simulated workcells share (not a backend: it has no SPEC): the impedance-controlled
arm and its configs (`arm`), the Pinocchio model and the Cartesian impedance controller
(`control`; the real arm borrows its kinematics) and the cloth health check (`cloth_health`).
"""
