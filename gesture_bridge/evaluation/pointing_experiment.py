"""The pointing paper's experiment in simulation: per-marker pointing error through our pipeline.

The paper (../shared/papers/pointing-gestures-linear-hri.md, §7–8) had operators point
ten times at each of 6 horizontal and 3 vertical markers and confirm with the pistol; it
reports the mean Euclidean error per marker (Tables 2–3) and the per-axis dispersion
(Tables 4–5), without (1st variant) and with (2nd variant) visual feedback.

:func:`run_pointings` has the synthetic performer do the same in a cell: for every marker,
``reps`` times: POINT at it, PISTOL, rest. Its frames go through our pipeline exactly as in
the controller: optionally the 1€ frame filter, the vocabulary's recognizers and
:class:`gesture_bridge.control.point_and_go.PointAndGo`, which intersects the index ray
with the cell's surfaces and, on the pistol, averages the window before the thumb came
out. The decoder is simulated by answering each MOVE ``OK`` then ``DONE``. The noise
models are :data:`NOISE_MODELS`; ``tools/eval_pointing.py`` is the command line and
describes the figures.

:func:`summarize` and :func:`overall` give the paper's statistics: the mean Euclidean
error of the confirmed spot against the marker, the dispersion (sample standard
deviation, ddof 1) along the surface's two in-plane axes, and the *pipeline error*: the
distance of the confirmed spot from the true intersection, the mean hit of the noise-free
rays over the same window (what our tracking-to-target code adds).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from gesture_bridge.control.point_and_go import PointAndGo, pointing_ray
from gesture_bridge.frames import HandFrame
from gesture_bridge.sources.performer import Performer, make_script
from gesture_bridge.tracking.cell import Cell
from gesture_bridge.tracking.filters import FrameFilter
from gesture_bridge.vocabulary import Vocabulary

__all__ = ["NOISE_MODELS", "PAPER_DISPERSION", "PAPER_ERROR", "PAPER_WITH_FEEDBACK_MM",
           "PIPELINE_GOAL_MM", "MarkerSummary", "Pointing", "RunResult", "evaluate",
           "overall", "pointing_script", "run_pointings", "summarize"]

NOISE_MODELS: dict[str, dict[str, float]] = {
    "none": {"noise_hand": 0.0, "tremor": 0.0, "dropout": 0.0, "frame_drop": 0.0},
    "leap": {"noise_hand": 0.002, "tremor": 0.003, "dropout": 0.01, "frame_drop": 0.002},
    "human": {"noise_hand": 0.002, "tremor": 0.003, "dropout": 0.01, "frame_drop": 0.002,
              "aim_bias": 1.0, "aim_wander": 0.5, "pistol_shift": 1.0},
}
"""Performer settings of each noise model: ``none`` (no sensor noise, tremor or dropouts,
exact aim); ``leap`` (σ 2 mm jitter on every joint and axis, 3 mm 8–12 Hz tremor, 1 % hand
dropouts, 0.2 % missing frames; exact aim); ``human`` (``leap`` plus a σ 1° constant aim
error per pointing, a 0.5° slow aim drift and a σ 1° aim jump as the thumb comes out)."""

#: The paper's results, mm: marker -> (1st variant, 2nd variant) mean Euclidean error
#: (Tables 2, 3) and (x1, y1, x2, y2) dispersion (Tables 4, 5). Our H1..H6 / V1..V3 are
#: its markers 1..6 / 1..3 (their positions are reconstructed, see the cell file).
PAPER_ERROR: dict[str, tuple[float, float]] = {
    "H1": (33.42, 12.16), "H2": (54.18, 14.81), "H3": (70.71, 18.68), "H4": (50.88, 12.60),
    "H5": (63.99, 17.64), "H6": (51.45, 12.54), "H": (54.11, 14.74),
    "V1": (49.77, 21.17), "V2": (40.56, 15.62), "V3": (47.25, 20.21), "V": (45.86, 19.0),
}
PAPER_DISPERSION: dict[str, tuple[float, float, float, float]] = {
    "H1": (22.42, 35.32, 4.94, 14.07), "H2": (50.14, 36.93, 13.28, 8.35),
    "H3": (26.92, 65.54, 11.24, 17.64), "H4": (20.08, 44.55, 4.91, 13.99),
    "H5": (44.31, 52.0, 15.46, 22.34), "H6": (38.71, 43.99, 9.06, 22.82),
    "H": (33.77, 46.39, 9.81, 16.53),
    "V1": (46.10, 37.44, 14.47, 20.79), "V2": (27.74, 40.20, 5.61, 17.93),
    "V3": (32.88, 43.96, 12.66, 19.40), "V": (35.57, 40.53, 10.91, 19.37),
}
PAPER_WITH_FEEDBACK_MM = 14.74
"""The paper's overall mean error with visual feedback, horizontal markers (Table 2)."""
PIPELINE_GOAL_MM = 1.0


@dataclass
class Pointing:
    """One scripted pointing and what the pipeline made of it (G, metres)."""

    marker: str
    rep: int
    target: list[float]
    confirmed: bool
    spot: list[float] | None = None
    truth: list[float] | None = None
    error_mm: float | None = None
    pipeline_error_mm: float | None = None
    why: str = ""


@dataclass
class MarkerSummary:
    marker: str
    surface: str
    axes: tuple[str, str]
    n: int
    confirmed: int
    mean_error_mm: float
    dispersion_mm: tuple[float, float]
    pipeline_mean_mm: float
    pipeline_max_mm: float
    paper_error_mm: tuple[float, float] | None = None
    paper_dispersion_mm: tuple[float, float, float, float] | None = None


@dataclass
class RunResult:
    model: str
    filter: str
    markers: list[MarkerSummary] = field(default_factory=list)
    overall: dict[str, float] = field(default_factory=dict)
    pointings: list[Pointing] = field(default_factory=list)


# --- the experiment -------------------------------------------------------------------------

def pointing_script(cell: Cell, markers: Sequence[str], reps: int, *, hold: float,
                    pistol: float, rest: float, model: str, seed: int,
                    hand_origin: Sequence[float]):
    """The performer script: per marker, ``reps`` × (POINT ``hold`` s, PISTOL, rest)."""
    steps: list[tuple] = [("idle", 1.0)]
    for name in markers:
        at = [float(c) for c in cell.markers[name].point_G]
        for _ in range(reps):
            steps += [("POINT", hold, at), ("PISTOL", pistol), ("idle", rest)]
    return make_script(steps, seed=seed, sensors=["hand"], hand="right",
                       hand_origin=tuple(hand_origin), **NOISE_MODELS[model])


def run_pointings(cell: Cell, vocabulary: Vocabulary, model: str, *,
                  markers: Sequence[str], reps: int = 10, filter_preset: str | None = None,
                  seed: int = 1, hold: float = 1.2, pistol: float = 0.5, rest: float = 0.8,
                  window: float = 0.3, hand_origin: Sequence[float] | None = None
                  ) -> list[Pointing]:
    """Run the experiment for one noise model; one :class:`Pointing` per scripted pointing.

    ``hand_origin`` (G, m): where the performer's hand works above; default the cell's
    ``leap`` sensor position (the paper's T_LG translation), else the origin.
    """
    if model not in NOISE_MODELS:
        raise ValueError(f"unknown noise model {model!r} (models: {', '.join(NOISE_MODELS)})")
    if hand_origin is None:
        leap = cell.sensors.get("leap")
        hand_origin = leap[:3, 3].tolist() if leap is not None else (0.0, 0.0, 0.0)
    script = pointing_script(cell, markers, reps, hold=hold, pistol=pistol, rest=rest,
                             model=model, seed=seed, hand_origin=hand_origin)
    performer = Performer(script)
    labels = [lab for lab in performer.labels if lab.gesture == "POINT"]
    order = [(name, k) for name in markers for k in range(reps)]
    assert len(labels) == len(order)

    recognizer = vocabulary.recognizer()
    machine = PointAndGo.from_vocabulary(cell, vocabulary, window=window)
    filt = FrameFilter(filter_preset) if filter_preset else None
    confirms: list = []
    seq = 0
    for frame in performer.iter_frames():
        if not isinstance(frame, HandFrame):
            continue
        if filt is not None:
            frame = filt.process(frame)
            if frame is None:
                continue
        machine.on_frame(frame)
        for ev in recognizer.feed(frame):
            for _cmd in machine.on_event(ev):
                seq += 1
                confirms.append(machine.last_confirmation)
                machine.on_decoder_reply(f"{seq} OK")
                machine.on_decoder_event(f"* DONE seq={seq}")
    truth_rays = _clean_hits(performer, cell)

    out: list[Pointing] = []
    for k, (lab, (name, rep)) in enumerate(zip(labels, order, strict=True)):
        # the confirm of this pointing falls between its label start and the next one's
        t_next = labels[k + 1].start if k + 1 < len(labels) else math.inf
        mine = [c for c in confirms if lab.start <= c.t < t_next]
        target = [float(c) for c in cell.markers[name].point_G]
        if not mine:
            out.append(Pointing(name, rep, target, False, why=_why(machine, lab.start, t_next)))
            continue
        c = mine[0]
        truth = _mean_hit(truth_rays, *c.window)
        spot = c.spot_G
        p = Pointing(name, rep, target, True, spot=spot.tolist(),
                     error_mm=float(np.linalg.norm(spot - np.array(target))) * 1000.0)
        if truth is not None:
            p.truth = truth.tolist()
            p.pipeline_error_mm = float(np.linalg.norm(spot - truth)) * 1000.0
        out.append(p)
    return out


def _clean_hits(performer: Performer, cell: Cell) -> tuple[np.ndarray, np.ndarray]:
    """(times, hits (N, 3) with NaN rows for no hit) of the noise-free frames' index rays."""
    times, hits = [], []
    for frame in performer.iter_frames(clean=True):
        if not isinstance(frame, HandFrame) or not frame.hands:
            continue
        ray = pointing_ray(frame.hands[0])
        h = cell.hit(*ray) if ray is not None else None
        times.append(frame.timestamp)
        hits.append(h.point_G if h is not None else np.full(3, np.nan))
    return np.array(times), np.array(hits).reshape(-1, 3)


def _mean_hit(rays: tuple[np.ndarray, np.ndarray], t0: float, t1: float) -> np.ndarray | None:
    times, hits = rays
    sel = (times >= t0 - 1e-9) & (times <= t1 + 1e-9)
    pts = hits[sel]
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    return pts.mean(axis=0) if len(pts) else None


def _why(machine: PointAndGo, t0: float, t1: float) -> str:
    for line in machine.feedback:
        try:
            t = float(line[1:line.index("]")])
        except ValueError:
            continue
        if t0 <= t < t1 and ("nothing moves" in line or "ignored" in line):
            return line.split("] ", 1)[1]
    return "no pistol recognized"


# --- statistics -------------------------------------------------------------------------------

def _axes(cell: Cell, surface: str) -> tuple[tuple[str, str], tuple[int, int]]:
    s = cell.surfaces[surface]
    k = int(np.argmax(np.abs(s.normal)))
    keep = tuple(i for i in range(3) if i != k)
    return (("x", "y", "z")[keep[0]], ("x", "y", "z")[keep[1]]), keep  # type: ignore[return-value]


def summarize(cell: Cell, pointings: Iterable[Pointing]) -> list[MarkerSummary]:
    """Per-marker statistics in the paper's shape (mm)."""
    by: dict[str, list[Pointing]] = {}
    for p in pointings:
        by.setdefault(p.marker, []).append(p)
    out = []
    for name, ps in by.items():
        surface = cell.markers[name].surface or next(iter(cell.surfaces))
        (a, b), (i, j) = _axes(cell, surface)
        ok = [p for p in ps if p.confirmed and p.spot is not None]
        errs = [p.error_mm for p in ok if p.error_mm is not None]
        pipe = [p.pipeline_error_mm for p in ok if p.pipeline_error_mm is not None]
        spots = np.array([p.spot for p in ok]).reshape(-1, 3) * 1000.0
        disp = (float(np.std(spots[:, i], ddof=1)), float(np.std(spots[:, j], ddof=1))) \
            if len(spots) >= 2 else (math.nan, math.nan)
        out.append(MarkerSummary(
            marker=name, surface=surface, axes=(a, b), n=len(ps), confirmed=len(ok),
            mean_error_mm=float(np.mean(errs)) if errs else math.nan, dispersion_mm=disp,
            pipeline_mean_mm=float(np.mean(pipe)) if pipe else math.nan,
            pipeline_max_mm=float(np.max(pipe)) if pipe else math.nan,
            paper_error_mm=PAPER_ERROR.get(name), paper_dispersion_mm=PAPER_DISPERSION.get(name)))
    return out


def _finite_mean(xs: Sequence[float]) -> float:
    vals = [x for x in xs if math.isfinite(x)]
    return float(np.mean(vals)) if vals else math.nan


def overall(summaries: Sequence[MarkerSummary], pointings: Sequence[Pointing]) -> dict:
    """Overall figures per surface (the paper's "overall" rows) and for the pipeline."""
    res: dict[str, float] = {}
    for surface in dict.fromkeys(s.surface for s in summaries):
        names = {s.marker for s in summaries if s.surface == surface}
        errs = [p.error_mm for p in pointings if p.marker in names and p.error_mm is not None]
        res[f"{surface}_mean_error_mm"] = float(np.mean(errs)) if errs else math.nan
        disp = [s.dispersion_mm for s in summaries if s.surface == surface]
        res[f"{surface}_dispersion_a_mm"] = _finite_mean([d[0] for d in disp])
        res[f"{surface}_dispersion_b_mm"] = _finite_mean([d[1] for d in disp])
    errs = [p.error_mm for p in pointings if p.error_mm is not None]
    pipe = [p.pipeline_error_mm for p in pointings if p.pipeline_error_mm is not None]
    res["mean_error_mm"] = float(np.mean(errs)) if errs else math.nan
    res["pipeline_mean_mm"] = float(np.mean(pipe)) if pipe else math.nan
    res["pipeline_max_mm"] = float(np.max(pipe)) if pipe else math.nan
    res["unconfirmed"] = float(sum(1 for p in pointings if not p.confirmed))
    res["pointings"] = float(len(pointings))
    return res


def evaluate(cell: Cell, vocabulary: Vocabulary, configs: Sequence[tuple[str, str]],
             **kw) -> list[RunResult]:
    """Run every (model, filter preset or ``none``) configuration."""
    results = []
    for model, preset in configs:
        ps = run_pointings(cell, vocabulary, model,
                           filter_preset=None if preset == "none" else preset, **kw)
        sums = summarize(cell, ps)
        results.append(RunResult(model, preset, sums, overall(sums, ps), ps))
    return results
