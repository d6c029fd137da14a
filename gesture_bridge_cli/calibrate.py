"""``gesture-bridge calibrate``: two hand sensors' relative pose from the hand itself, into a cell.

``--source A=SPEC --source B=SPEC`` (exactly two, e.g. ``bottom=replay:b.jsonl
side=replay:s.jsonl``) are read in their sensors' own coordinates (``frame="sensor"``);
:func:`gesture_bridge.tracking.selfcal.calibrate_pair` estimates ᴬT_B; the residual and
the pairs used are printed, and the cell file ``-o`` gets

    sensors:
      A: {matrix: T_G_A}            # kept from the base cell, else A's default
      B: {matrix: T_G_A · ᴬT_B}

``--offset-ms auto`` finds B's clock offset first
(:func:`gesture_bridge.tracking.selfcal.estimate_clock_offset`, from the palm speed).
T_G_A is the base cell's entry for A if it has one, else the default transform of the
coordinate frame A's frames are in (``leap``: LEAP_TO_G; ``G``: identity). The base cell is
``--cell`` if given, else ``-o`` if it exists (its other keys are kept; PyYAML rewrites it
without its comments), else a new cell with one unbounded table plane z = 0 (a cell needs a
surface; edit it). The written file is loaded back with :meth:`Cell.from_yaml` before the
command reports success. Exit 0 on success, 1 when the data cannot determine the transform
(the reason is printed), 2 on unreadable input.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import sys
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from gesture_bridge.frames import HandFrame


def parse_named_source(text: str) -> tuple[str, str]:
    """``"bottom=replay:b.jsonl"`` → ``("bottom", "replay:b.jsonl")``; ValueError if unnamed
    (:func:`gesture_bridge.sources.multi.parse_named_source`, as the controller reads it)."""
    from gesture_bridge.sources.multi import parse_named_source as parse

    name, spec = parse(text, require_name=True)
    assert name is not None
    return name, spec


def read_hand_frames(spec: str) -> list[HandFrame]:
    """Every hand frame of the source ``spec``, in its sensor's coordinates."""
    from gesture_bridge.sources import open_source

    with open_source(spec, frame="sensor") as source:
        return [f for f in source.iter_frames() if isinstance(f, HandFrame)]


def _matrix_entry(m: np.ndarray, scale: float) -> dict[str, Any]:
    out = np.array(m, dtype=float)
    out[:3, 3] /= scale
    return {"matrix": [[float(v) for v in row] for row in out]}


def write_cell(path: Path, base: Path | None, transforms: dict[str, np.ndarray],
               comment: str) -> None:
    """Write ``transforms`` (T_G_sensor, metres) into the cell at ``path`` (see module doc)."""
    import yaml

    doc: dict[str, Any]
    if base is not None:
        loaded = yaml.safe_load(base.read_text(encoding="utf-8"))
        doc = dict(loaded) if isinstance(loaded, dict) else {}
    else:
        doc = {"cell": path.stem, "units": "m",
               "surfaces": {"table": {"horizontal": 0}}}
    scale = {"m": 1.0, "mm": 1e-3}.get(str(doc.get("units", "m")), 1.0)
    sensors = dict(doc.get("sensors") or {})
    for name, m in transforms.items():
        sensors[name] = _matrix_entry(m, scale)
    doc["sensors"] = sensors
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    path.write_text(header + text, encoding="utf-8")


def main(args: argparse.Namespace, out: TextIO | None = None, err: TextIO | None = None) -> int:
    """Run the subcommand (see the module docstring); ``out``/``err`` default to stdout/stderr."""
    out = out if out is not None else sys.stdout
    err = err if err is not None else sys.stderr
    from gesture_bridge.sources.base import SourceError
    from gesture_bridge.tracking.calibration import SensorCalibration
    from gesture_bridge.tracking.cell import Cell, CellError
    from gesture_bridge.tracking.selfcal import (
        SelfCalConfig,
        SelfCalibrationError,
        calibrate_pair,
        estimate_clock_offset,
    )

    prog = "gesture-bridge calibrate"
    try:
        named = [parse_named_source(s) for s in args.source]
        if len(named) != 2 or named[0][0] == named[1][0]:
            raise ValueError("give exactly two --source NAME=SPEC with different names")
        auto = str(args.offset_ms).strip().lower() == "auto"
        try:
            offset_ms = 0.0 if auto else float(args.offset_ms)
        except ValueError:
            raise ValueError(f"--offset-ms {args.offset_ms!r}: a number of ms or auto") from None
        config = SelfCalConfig(tolerance=args.tolerance_ms / 1000.0, offset=offset_ms / 1000.0,
                               min_pairs=args.min_pairs)
        output = Path(args.output)
        base = Path(args.cell) if args.cell else (output if output.exists() else None)
        base_cell = Cell.from_yaml(base) if base is not None else None
        (name_a, spec_a), (name_b, spec_b) = named
        frames_a, frames_b = read_hand_frames(spec_a), read_hand_frames(spec_b)
    except (ValueError, OSError, SourceError, CellError) as e:
        print(f"{prog}: {e}", file=err)
        return 2
    if not frames_a or not frames_b:
        empty = name_a if not frames_a else name_b
        print(f"{prog}: source {empty} has no hand frames", file=err)
        return 2
    try:
        if auto:
            offset = estimate_clock_offset(frames_a, frames_b)
            config = dataclasses.replace(config, offset=offset)
            print(f"clock offset {name_b} - {name_a}: {offset * 1000:.1f} ms (from the palm "
                  "speed)", file=out)
        result = calibrate_pair(frames_a, frames_b, config)
    except SelfCalibrationError as e:
        print(f"{prog}: cannot calibrate {name_b} to {name_a} ({e.reason}): {e}", file=err)
        return 1

    frame_a = frames_a[0].frame_id
    if base_cell is not None and name_a in base_cell.sensors:
        t_g_a = np.array(base_cell.sensors[name_a])
        whence = f"{name_a} from {base}"
    else:
        try:
            t_g_a = SensorCalibration.default().transform(frame_a)
        except ValueError as e:
            print(f"{prog}: {name_a}: {e}; give --cell with a transform for {name_a}", file=err)
            return 2
        whence = f"{name_a} the default of its '{frame_a}' frame"
    t_g_b = t_g_a @ result.transform
    deg = np.degrees(np.arccos(np.clip((np.trace(result.transform[:3, :3]) - 1) / 2, -1, 1)))
    print(f"{name_b} -> {name_a}: translation "
          f"{np.round(result.transform[:3, 3] * 1000, 1).tolist()} mm, rotation {deg:.1f} deg",
          file=out)
    print(result.summary(), file=out)
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    comment = (f"sensors {name_a}, {name_b}: gesture-bridge calibrate, {stamp}\n"
               f"{name_a} = {spec_a}\n{name_b} = {spec_b}\n"
               f"T_G_{name_a}: {whence}; T_G_{name_b} = T_G_{name_a} . {name_a}_T_{name_b}\n"
               f"{result.summary()}")
    try:
        write_cell(output, base, {name_a: t_g_a, name_b: t_g_b}, comment)
        Cell.from_yaml(output)
    except (OSError, CellError) as e:
        print(f"{prog}: writing {output}: {e}", file=err)
        return 2
    print(f"wrote sensors {name_a} and {name_b} to {output}", file=out)
    return 0
