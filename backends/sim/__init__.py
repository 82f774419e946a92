"""What the simulated workcells share (not a backend: it has no SPEC): the arm's settings
(`arm_config`, with the impedance law's `gains`: numpy only, so a config is checked without the
robot model), its kinematic poses and reach (`arm_poses`), the impedance-controlled arm and its
press-and-drag (`impedance_arm`, `drag_result`), the Cartesian impedance controller on the
Pinocchio model (`control`), the camera (`camera`), the workcell with its operator's steps and
the simulator's truth (`workcell`), the config parsing of a simulated backend
(`config_parsing`), the cloth health check (`cloth_health`) and the engines' parameter checks
(`validation`).
"""
