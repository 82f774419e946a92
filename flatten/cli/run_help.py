"""`python -m flatten.run --help`: what a trial can be (each config group's options with the
first sentence of its YAML's comment, each backend's own summary), the keys most set, and
where the outputs go. Read from conf/ and the backends' specs, so it says what there is."""

from __future__ import annotations

import re
import shutil
import textwrap
from typing import Any

from flatten.config import CONF_DIR, group_options

# The keys a first hour sets, and what each does (the values shown are the composed defaults).
KEYS = (
    ("trial", "with the operator, seeds the wrinkling: every method meets the same cloth"),
    ("seed", "null: derived from the operator and the trial"),
    ("protocol.max_steps", "press-and-drags at most"),
    ("protocol.flat_threshold", "flat when R = F / C is above it"),
    ("protocol.stop_at_flat", "false: always max_steps drags"),
    ("protocol.view", "follow: the camera moves over a cloth that slid; fixed: never"),
    ("method.params.KEY", "the method's own parameters"),
    ("calibration", "or file:DIR/hand_eye.yaml (python -m flatten.calibrate)"),
    ("strip", "write steps.png"),
    ("record.video", "write trial.mp4"),
    ("record.mcap", "write trial.mcap (Foxglove; python -m flatten.export reads it)"),
    ("record.rerun", "write trial.rrd (rerun trial.rrd)"),
    ("record.rerun_connect", "stream to a Rerun viewer too: host:port, a rerun+http:// URL, or true"),
    ("verbose", "false: no line per step on stderr"),
    ("resume", "false: redo a sweep's job whose results.json is complete"),
)


def clip(text: str, width: int) -> str:
    """`text` in `width` characters: cut before the last aside that fits ("; ", " (", ", ",
    ": ", in that order, outside brackets), or else at a word, with "..."."""
    if len(text) <= width:
        return text
    depth, outside = 0, []
    for c in text:
        outside.append(depth == 0)
        depth += (c in "({[") - (c in ")}]")
    for mark in ("; ", " (", ", ", ": "):
        cuts = [i for i in range(int(0.4 * width), width + 1) if text.startswith(mark, i) and outside[i]]
        if cuts:
            return text[: cuts[-1]]
    return textwrap.shorten(text, width=width, placeholder=" ...")


def yaml_summary(group: str, option: str, width: int = 100) -> str:
    """The first sentence of the comment that opens conf/GROUP/OPTION.yaml (not its `@package`
    line), cut to `width` characters (`clip`)."""
    lines = []
    for line in (CONF_DIR / group / f"{option}.yaml").read_text().splitlines():
        if not line.startswith("#"):
            break
        text = line.lstrip("#").strip()
        if not text.startswith("@package"):
            lines.append(text)
    text = " ".join(lines)
    sentence = re.split(r"(?<=[.!?])\s", text, maxsplit=1)[0] if text else ""
    return clip(sentence.rstrip("."), width)


def defaults() -> tuple[dict[str, str], Any]:
    """Each group's default option, and the composed default config."""
    from flatten.config import compose_config

    cfg = compose_config([])
    chosen = {g: str(cfg[g].name) for g in ("backend", "cloth", "method", "operator", "protocol")}
    return chosen, cfg


def value_of(cfg: Any, key: str) -> str:
    from omegaconf import OmegaConf

    if key.endswith(".KEY"):
        return "..."
    value = OmegaConf.select(cfg, key, default=None)
    if isinstance(value, bool):
        return "true" if value else "false"
    return "null" if value is None else str(value)


def help_text() -> str:
    from flatten.backends import backend_specs

    chosen, cfg = defaults()
    width = max(80, min(shutil.get_terminal_size((110, 20)).columns, 120))

    def listing(title: str, group: str, rows: list[tuple[str, str]]) -> list[str]:
        name_width = max(len(n) for n, _ in rows) + 2
        out = [f"{title} ({group}=NAME; default {chosen.get(group, rows[0][0])}):"]
        for name, summary in rows:
            out.append(f"  {name:<{name_width}}{clip(summary, width - name_width - 2)}".rstrip())
        return out

    specs = backend_specs()
    lines = [
        "usage: python -m flatten.run [GROUP=NAME ...] [KEY=VALUE ...]         one trial",
        "       python -m flatten.run -m GROUP=A,B trial=0,1,2 [KEY=VALUE ...]   a sweep: a trial per combination",
        "",
        "One flattening trial, the paper's 7 steps: lay the cloth flat and capture its coverage C, wrinkle it,",
        "then press-and-drag until R = F / C > protocol.flat_threshold or protocol.max_steps drags.",
        "A line per step on stderr, one JSON line on stdout at the end (R with as many digits as tell",
        "flat from not flat). A first trial without a simulator: python -m flatten.run backend=synthetic",
        "",
    ]
    lines += listing("methods", "method", [(m, yaml_summary("method", m)) for m in group_options("method")])
    lines += [""] + listing("backends", "backend", [(n, s.summary) for n, s in specs.items()])
    lines += [""] + listing("operators, how step 3 wrinkles the cloth", "operator",
                            [(o, yaml_summary("operator", o)) for o in group_options("operator")])
    lines += [""] + listing("protocols", "protocol", [(p, yaml_summary("protocol", p)) for p in group_options("protocol")])
    lines += [""] + listing("cloths, in simulation", "cloth", [(c, yaml_summary("cloth", c)) for c in group_options("cloth")])
    lines += ["", f"perception=NAME: segmentation and Gabor settings ({', '.join(group_options('perception'))}; "
              "default: the backend's)", ""]
    lines += ["keys (KEY=VALUE; the default shown; a key the config does not know is refused):"]
    key_width = max(len(f"{k}={value_of(cfg, k)}") for k, _ in KEYS) + 2
    for key, what in KEYS:
        lines.append(f"  {key + '=' + value_of(cfg, key):<{key_width}}{clip(what, width - key_width - 2)}")
    lines += [
        f"  {'backend.SECTION.KEY=V':<{key_width}}the backend's (conf/backend/NAME.yaml); one its YAML lacks: +KEY=V",
        "",
        "outputs:",
        "  one trial: outputs/DATE/TIME_BACKEND_METHOD_OPERATOR_tTRIAL/ (hydra.run.dir=DIR to choose)",
        "  a sweep:   multirun/PROTOCOL/BACKEND/METHOD/OPERATOR/trial_N/ (hydra.sweep.dir=DIR), a job a folder;",
        "             at its end a table of method x operator on stdout and in summary.md and summary.csv there;",
        "             the same sweep run again skips the trials already complete",
        "  each trial: results.json (written last: every step's R, the drags, stop_reason), steps.png (each",
        "             decision on the image it was made on), trial.mp4, trial.mcap, trial.rrd",
        "  Ctrl-C or SIGTERM ends the trial where it is: results.json with complete: false, the files closed,",
        "             exit 130 or 143",
        "",
        "more: --cfg job prints the whole config; --hydra-help Hydra's own flags; python -m flatten.report DIR",
        "      tabulates a sweep; README.md",
    ]
    return "\n".join(lines)
