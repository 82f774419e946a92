"""The columns of the demonstration datasets: what `python -m flatten.export` writes and
`flatten.learning.data` reads. It imports nothing of flatten's, so that the writer (which reads
the recordings, flatten.record) and the reader (which the learned policy's training takes)
each take it without importing the other."""

from __future__ import annotations

IMAGE_KEY = "observation.image"
STATE_NAMES = ["x", "y", "z", "qx", "qy", "qz", "qw", "coverage", "relative_coverage"]
# (no dz: the drag is horizontal by construction, and a constant column's standard deviation
# in LeRobot's meta/stats.json would be 0, which its normalisation divides by)
ACTION_NAMES = ["u", "v", "x", "y", "z", "du", "dv", "dx", "dy"]
# the change of R an action brought, by whose R: the camera's (LeRobot's usual next.reward) or the
# whole cloth's (simulated trials); each as a LeRobot column and as a robomimic demo's dataset
REWARD_COLUMNS = {"camera": ("next.reward", "rewards"), "cloth": ("next.cloth_reward", "cloth_rewards")}
DEFAULT_TASK = "Flatten the cloth: press a finger onto it and drag it until the cloth covers 99 % of its flat area."
