"""The Franka Panda with the paper's finger, as both cells know it (not a backend: it has no
SPEC): its URDF and frames (`robot_model`), its Pinocchio kinematics and inverse kinematics
(`kinematics`) and the minimum-jerk motion profile every arm follows (`motion`). The
simulated cells (backends/sim/) and the real one (backends/real/) import this kit, never
each other."""
