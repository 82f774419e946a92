"""Starting Warp and choosing the cloth's device: a machine without CUDA is a supported place to
run, so Warp's banner about the missing driver is kept off the terminal."""

from __future__ import annotations

import os
import sys
import tempfile

import warp as wp

NO_CUDA_BANNER = b"Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"


def _init_warp() -> None:
    """wp.init() without the banner its C code prints on a machine with no CUDA driver (a
    CPU machine is a supported place to run, not a fault); anything else it says is passed on."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        caught.seek(0)
        said = [line for line in caught.read().splitlines(keepends=True) if not line.startswith(NO_CUDA_BANNER)]
    if said:
        sys.stderr.buffer.write(b"".join(said))
        sys.stderr.flush()


def resolve_device(device: str) -> str:
    _init_warp()  # idempotent; deferred to first use so importing this module stays cheap
    if device == "auto":
        return "cuda" if wp.is_cuda_available() else "cpu"
    if device.startswith("cuda") and not wp.is_cuda_available():
        raise RuntimeError(f"WarpCloth: device {device!r} requested but CUDA is not available here")
    if device != "cpu" and not device.startswith("cuda"):
        raise ValueError(f"WarpCloth: device must be 'cpu', 'cuda[:n]' or 'auto', got {device!r}")
    return device
