"""Which contact settings hold a pressed fingertip on MuJoCo's flex towel (backends/mujoco_towel).

The flat drag of tests/backends/test_referee.py (ball pressed with 4 N at (0, 0.115), dragged
8 cm along +y) under each setting: where the ball's bottom got to (the cloth's top is 3 mm above
the table), the normal force the table carries (4.48 N when the press goes through the cloth,
0.48 N when the ball stands on the table itself), and how much of the ball's travel the towel
followed (Coulomb: all of it). Writes contact_probe.txt beside this file.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/paper-study/towel/referee/contact_probe.py
"""

from __future__ import annotations

from pathlib import Path

from backends.mujoco_towel.checks import drag_check
from backends.mujoco_towel.model import Referee

MUJOCO_DEFAULTS = dict(solref="0.02 1", solimp="0.9 0.95 0.001", cone="pyramidal", impratio=1.0)
SETTINGS = {
    "MuJoCo's contact defaults, 15 x 15": Referee(**MUJOCO_DEFAULTS),
    "MuJoCo's contact defaults, 21 x 21": Referee(n=21, **MUJOCO_DEFAULTS),
    "solref 0.004 s, default solimp, pyramidal": Referee(solimp="0.9 0.95 0.001", cone="pyramidal", impratio=1.0),
    "solref 0.004 s, solimp 0.99-0.999, pyramidal": Referee(cone="pyramidal", impratio=1.0),
    "solref 0.004 s, solimp 0.999-0.9999, pyramidal": Referee(solimp="0.999 0.9999 0.0005", cone="pyramidal",
                                                              impratio=1.0),
    "solref 0.004 s, solimp 0.99-0.999, elliptic, impratio 10": Referee(impratio=10.0),
    "solref 0.004 s, solimp 0.99-0.999, elliptic, impratio 100 (the referee's)": Referee(),
    "the referee's, 21 x 21": Referee(n=21),
    "the referee's at a 1 ms step (solref 0.002 s)": Referee(dt=0.001, solref="0.002 1"),
}

if __name__ == "__main__":
    lines = []
    for name, ref in SETTINGS.items():
        r = drag_check(ref=ref)
        line = (f"{name}: ball bottom min {r['ball_bottom_min_m'] * 1000:.2f} mm, table normal {r['table_n']:.2f} N, "
                f"press on the cloth {r['press_n']:.2f} N, towel followed {r['centroid_m'] / r['ball_m']:.2f} of the "
                f"ball's {r['ball_m'] * 1000:.0f} mm (patch {r['patch_m'] / r['ball_m']:.2f}), pull {r['pull_n']:.3f} N, "
                f"{r['cpu_per_sim_s']:.1f} CPU s per simulated s")
        print(line, flush=True)
        lines.append(line)
    (Path(__file__).parent / "contact_probe.txt").write_text("\n".join(lines) + "\n")
