"""The real workcell: a Franka arm through franky-control (FR3) or panda-python (Panda FER),
an Intel RealSense D435 (live or a .db3 recording) through pyrealsense2, a person at the
cell for the operator's steps, and a safety envelope that every motion passes first.

Nothing here imports a driver at module level: `backends.real.config` validates a config
without franky or pyrealsense2 installed.
"""

from backends.spec import BackendSpec

SPEC = BackendSpec(
    name="real",
    summary="a Franka arm (franky or panda-py) and a RealSense D435, with a person at the cell",
    simulated=False,
    config="backends.real.config:RealConfig",
    workcell="backends.real.workcell:make_real_workcell",
    bench=None,
)
