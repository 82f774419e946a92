"""How MuJoCo's figures move with the grid and the table (backends/mujoco_towel): Peirce's
cantilever against the cell size, the released ruck on three tables and two grids, the flipped
corner on the 21 x 21 grid. Writes sensitivity.txt beside this file.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/paper-study/towel/referee/sensitivity.py
"""

from __future__ import annotations

from pathlib import Path

from backends.mujoco_towel.checks import cantilever, flipped_corner, ruck_release
from backends.mujoco_towel.model import Referee
from flatten.cloth import ClothSpec, cantilever_chord_angle

if __name__ == "__main__":
    lines = []

    def say(line):
        print(line, flush=True)
        lines.append(line)

    spec = ClothSpec()
    say("Peirce's cantilever, 6 cm-wide strip held over 2 cm (flap and clamp widened where a cell is larger):")
    for cell, flap in ((0.0025, 0.06), (0.003, 0.06), (0.004, 0.06), (0.005, 0.06), (0.0075, 0.06), (0.01, 0.06),
                       (0.0175, 0.07), (0.025, 0.05), (0.025, 0.075)):
        r = cantilever(spec, Referee(flex_radius=0.001), spacing_m=cell, flap_m=flap, width_m=max(0.06, 2 * cell),
                       clamp_m=max(0.02, 2 * cell))
        say(f"  cell {cell * 1000:.1f} mm, free {r['free_m'] * 100:.1f} cm: chord {r['chord_deg']:.1f} deg (elastica at c = 3 cm "
            f"{cantilever_chord_angle(r['free_m'], 0.03):.1f}), c {r['bending_length_m'] * 100:.2f} cm, "
            f"{r['cpu_per_sim_s']:.2f} CPU s per simulated s")
    say("A ruck laid 15.6 cm long with 5 cm excess and let go (heights every 0.1 s, mm):")
    for name, s, ref in (("table 0.26, 15 x 15", spec, Referee()), ("table 0.26, 21 x 21", spec, Referee(n=21)),
                         ("table 0.8, 15 x 15", ClothSpec(friction_table=0.8), Referee()),
                         ("table 1.2, 15 x 15", ClothSpec(friction_table=1.2), Referee()),
                         ("table 0.8, 21 x 21", ClothSpec(friction_table=0.8), Referee(n=21))):
        r = ruck_release(s, ref)
        say(f"  {name}: " + ", ".join(f"{h * 1000:.1f}" for h in r["heights_m"]) +
            f"; span {r['span_start_m'] * 100:.1f} -> {r['span_m'] * 100:.1f} cm, coverage {r['coverage']:.3f}, "
            f"{r['cpu_per_sim_s']:.1f} CPU s per simulated s")
    say("A flipped corner pressed 2 cm inside its tip and dragged 8 cm towards the crease, 21 x 21:")
    for fc in (0.8, 0.2):
        r = flipped_corner(ClothSpec(friction_cloth=fc), Referee(n=21))
        say(f"  cloth on cloth {fc}: fold {r['reach_m'] * 100:.1f} cm, coverage {r['coverage_folded']:.3f} -> "
            f"{r['coverage_after']:.3f}, ball {r['ball_m'] * 1000:.0f} mm, layer under it {r['moved_below_m'] * 1000:.0f} mm "
            f"({r['below_n']} vertices), flap {r['moved_flap_m'] * 1000:.0f} mm, rest {r['moved_rest_m'] * 1000:.0f} mm, "
            f"{r['cpu_per_sim_s']:.1f} CPU s per simulated s")
    (Path(__file__).parent / "sensitivity.txt").write_text("\n".join(lines) + "\n")
