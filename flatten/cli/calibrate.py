"""`python -m flatten.calibrate [backend=sapien] [calibration.n_views=14] [calibration.method=park] [out=DIR]`

Eye-in-hand calibration on a workcell: lays (simulation) or asks for (real cell) the
chessboard of data/chessboard.yaml, moves the arm through reachable views around it,
solves tool_T_cam and writes DIR/hand_eye.yaml. Where the backend knows the true
mounting it also reports the error, and the pixel-to-base error it leads to. Then:
`python -m flatten.run calibration=file:DIR/hand_eye.yaml`.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from flatten.calibration import CalibrationError, CalibrationParams, Calibrator, Chessboard, plan_views, write_hand_eye
from flatten.checked_dataclass import dataclass_from
from flatten.cli.args import exit_with_help, help_requested, parse_overrides, take_group
from flatten.config import CONF_DIR, check_choice, compose_trial
from flatten.errors import UsageError, fail
from flatten.geometry import invert, pixel_to_base, transform
from flatten.hal import BackendError, Workcell

BOARD_FILE = CONF_DIR.parent / "data" / "chessboard.yaml"


def chain_error_mm(cell: Workcell, tool_T_cam: np.ndarray, n: int = 40, seed: int = 0) -> float:
    """Max distance between table points and where the calibrated chain puts the pixels the
    true camera sees them at, from the observe pose (what a press would miss by)."""
    cell.arm.home()
    frame = cell.camera.capture()  # its base_T_cam is the simulator's truth
    rng = np.random.default_rng(seed)
    intr = frame.intrinsics
    pixels = np.column_stack([rng.uniform(40, intr.width - 40, n), rng.uniform(40, intr.height - 40, n)])
    chain = cell.arm.tool_pose() @ tool_T_cam
    errors = []
    for px in pixels:
        truth = pixel_to_base(tuple(px), intr, frame.base_T_cam, cell.table_z)
        seen = intr.project(transform(invert(frame.base_T_cam), truth[None]))[0]
        estimate = pixel_to_base(tuple(seen), intr, chain, cell.table_z)
        errors.append(np.linalg.norm(estimate - truth))
    return float(max(errors) * 1e3)


def calibrate(cell: Workcell, board: Chessboard, params: CalibrationParams, out: Path, seed: int = 0) -> dict[str, Any]:
    t0 = time.perf_counter()
    base_T_board = cell.show_chessboard(board)
    if base_T_board is not None:
        target = (base_T_board @ np.r_[board.center(), 1.0])[:3]
    else:  # a person laid the board under the camera: aim at the table point in the middle of the view
        frame = cell.observe()
        centre = ((frame.intrinsics.width - 1) / 2, (frame.intrinsics.height - 1) / 2)
        target = pixel_to_base(centre, frame.intrinsics, frame.base_T_cam, cell.table_z)
    poses = plan_views(target, cell.tool_T_cam, params, np.random.default_rng(seed), cell.arm.reachable)
    calibrator = Calibrator(board, params)
    views = calibrator.collect(poses, cell.arm.move_to, cell.arm.tool_pose, cell.camera.capture)
    result = calibrator.solve(views, truth=None if cell.truth is None else cell.truth.true_tool_T_cam())
    summary: dict[str, Any] = {"hand_eye": str(out / "hand_eye.yaml"), "method": params.method,
                               "views": len(views), "of": len(poses),
                               "mean_reprojection_px": round(result.mean_reprojection_px, 4),
                               "board_in_base_spread_mm": round(result.board_spread_mm, 3)}
    if result.error_vs_truth is not None:
        summary["error_vs_truth"] = {k: round(v, 4) for k, v in result.error_vs_truth.items()}
        summary["chain_error_mm"] = round(chain_error_mm(cell, result.tool_T_cam), 3)
        result.error_vs_truth["chain_error_mm"] = summary["chain_error_mm"]
    out.mkdir(parents=True, exist_ok=True)
    write_hand_eye(out / "hand_eye.yaml", result)
    summary["wall_time_s"] = round(time.perf_counter() - t0, 1)
    return summary


def main(argv: list[str]) -> dict[str, Any]:
    from flatten.backends import make_workcell

    positional, overrides = parse_overrides(argv)
    if positional:
        raise UsageError(f"unexpected argument {positional[0]!r}; write key=value")
    params = dataclass_from(CalibrationParams, {k: tuple(v) if isinstance(v, list) else v
                                                for k, v in take_group(overrides, "calibration").items()},
                            "calibration")
    out = Path(str(overrides.pop("out", f"outputs/calibrate/{time.strftime('%Y-%m-%d_%H-%M-%S')}")))
    seed = overrides.pop("seed", 0)
    hydra_overrides = [f"{k}={v}" for k, v in overrides.items()]
    if "backend" in overrides:
        check_choice("backend", str(overrides["backend"]))
    _, spec = compose_trial(hydra_overrides)
    board = Chessboard.from_yaml(BOARD_FILE)
    with make_workcell(spec.backend, spec.backend_config, spec.operator) as cell:
        summary = calibrate(cell, board, params, out, seed=int(seed))
    return {"backend": spec.backend} | summary


def command() -> None:
    """`python -m flatten.calibrate`: the result as JSON on stdout, a user's mistake as one line."""
    if help_requested(sys.argv[1:]):
        exit_with_help(__doc__)
    try:
        print(json.dumps(main(sys.argv[1:])), flush=True)
    except (UsageError, CalibrationError) as err:
        fail(str(err))
    except BackendError as err:
        fail(str(err), code=1)


if __name__ == "__main__":
    command()
