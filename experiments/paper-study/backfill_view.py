"""Adds the whole cloth's R and the share of it in view to results recorded before they were
part of results.json, from each trial's recording:

    .venv/bin/python experiments/paper-study/backfill_view.py SWEEP_DIR [SWEEP_DIR ...]

For every `results.json` under the folders without `cloth_in_view` whose `trial.mcap` holds the cloth
mesh at each capture (record.mesh=true, the default in simulation): at each capture after the
flat one (the wrinkled cloth, then one after each drag, as `relative_coverage` counts them),
the mesh's area seen from above over the flat cloth's, `cloth.size_m` squared as the workcell
takes it (`cloth_relative_coverage`), and the
share of its projection inside the image, from the camera's recorded calibration and pose
(`cloth_in_view`), both with the functions the framework records them with
(flatten/metrics.py); a `cloth_relative_coverage` recorded live is kept. Each file is rewritten
whole (flatten.run's atomic write), keeps every field it had and gains `backfilled` (what was
added, from what, at which commit).
Prints one line per trial and a summary.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from flatten.errors import UsageError, fail
from flatten.hal import Intrinsics
from flatten.job import write_json_atomic
from flatten.metrics import share_in_view, top_down_area
from flatten.provenance import git_state
from flatten.record import read_mcap


def _matrix(transform: Any) -> np.ndarray:
    T = np.eye(4)
    r = transform.rotation
    T[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
    T[:3, 3] = [transform.translation.x, transform.translation.y, transform.translation.z]
    return T


def _intrinsics(calibration: Any) -> Intrinsics:
    K = np.asarray(calibration.K, float).reshape(3, 3)
    distorted = calibration.distortion_model == "plumb_bob"
    return Intrinsics(width=int(calibration.width), height=int(calibration.height), fx=K[0, 0], fy=K[1, 1],
                      cx=K[0, 2], cy=K[1, 2], model="brown_conrady" if distorted else "none",
                      coeffs=tuple(calibration.D) if distorted else ())


def captures(mcap: Path) -> list[dict[str, Any]]:
    """Per capture in recording order: its stage, intrinsics, base_T_cam and cloth mesh."""
    found: list[dict[str, Any]] = []
    for message in read_mcap(mcap).messages:
        if message.topic == "/trial/frame":
            found.append({"stage": message.data["stage"]})
        elif not found:
            continue
        elif message.topic == "/camera/calibration":
            found[-1]["intrinsics"] = _intrinsics(message.data)
        elif message.topic == "/tf":
            chain = np.eye(4)
            for t in message.data.transforms:  # base -> tool -> camera (or base -> camera)
                chain = chain @ _matrix(t)
            found[-1]["base_T_cam"] = chain
        elif message.topic == "/scene":
            for entity in message.data.entities:
                if entity.id == "cloth" and entity.triangles:
                    tri = entity.triangles[0]
                    found[-1]["vertices"] = np.array([[p.x, p.y, p.z] for p in tri.points])
                    found[-1]["faces"] = np.asarray(tri.indices, np.int64).reshape(-1, 3)
    return found


def backfill(results: Path, commit: str | None) -> str:
    data = json.loads(results.read_text())
    if "cloth_in_view" in data:
        return "has it already"
    mcap = results.parent / "trial.mcap"
    if not mcap.is_file():
        return "no trial.mcap"
    seen = captures(mcap)
    keys = ("intrinsics", "base_T_cam", "vertices", "faces")
    if not seen or seen[0]["stage"] != "flat" or any(k not in c for c in seen for k in keys):
        return "the recording has no cloth mesh, camera or pose at every capture"
    later = seen[1:]
    if len(later) != len(data.get("relative_coverage") or []):
        return f"{len(later)} captures after the flat one, {len(data.get('relative_coverage') or [])} R values"
    size = ((data.get("config") or {}).get("cloth") or {}).get("size_m")
    # the flat area as Workcell.cloth_coverage takes it (the cloth's size squared), else the flat capture's mesh
    flat = float(size) ** 2 if isinstance(size, (int, float)) else top_down_area(seen[0]["vertices"], seen[0]["faces"])
    added = ["cloth_in_view"]
    if "cloth_relative_coverage" not in data:  # (recorded live from its commit on: kept as it is)
        data["cloth_relative_coverage"] = [top_down_area(c["vertices"], c["faces"]) / flat for c in later]
        added.insert(0, "cloth_relative_coverage")
    data["cloth_in_view"] = [share_in_view(c["vertices"], c["faces"], c["intrinsics"], np.linalg.inv(c["base_T_cam"]))
                             for c in later]
    data["backfilled"] = {"fields": added, "from": "trial.mcap",
                          "by": "experiments/paper-study/backfill_view.py", "commit": commit,
                          "flat_area": "cloth.size_m squared" if isinstance(size, (int, float)) else "the flat capture's mesh"}
    write_json_atomic(results, data)
    return "added " + ", ".join(added)


def main(argv: list[str]) -> None:
    if not argv or any(a.startswith("-") for a in argv):
        raise UsageError(f"usage: {__doc__.strip().splitlines()[2].strip()}")
    files = sorted(f for d in map(Path, argv) for f in ([d] if d.is_file() else d.glob("**/results.json")))
    if not files:
        raise UsageError(f"no results.json under {', '.join(argv)}")
    commit, _ = git_state()
    outcomes: dict[str, int] = {}
    for f in files:
        said = backfill(f, commit)
        outcomes[said] = outcomes.get(said, 0) + 1
        print(f"{f.parent}: {said}")
    print(json.dumps({"results": len(files), "outcomes": outcomes}))


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
