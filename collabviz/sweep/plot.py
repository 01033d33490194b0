"""A sweep as a PNG line plot (OpenCV: no plotting dependency)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .bands import format_value
from .evaluator import CONTACT
from .grid import Sweep


# --- the plot (OpenCV: no plotting dependency) ------------------------------

COLOURS_BGR = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148),
               (75, 86, 140), (194, 119, 227), (127, 127, 127), (34, 189, 188), (207, 190, 23)]


def plot_series(s: Sweep) -> tuple[str, list[tuple[str, list[float], list[float]]], list[str] | None]:
    """What the plot draws: x axis name, one (label, xs, ys) line per clip set (and
    all clips, when there are several sets; for a grid, per value of the second
    parameter), and tick labels for a choice parameter. ys: clips correct, or the
    balanced accuracy of contact (``y_axis``)."""
    a = s.axes[0]
    categorical = any(isinstance(v, str) for v in a.values)
    xpos = {v: float(i) if categorical else float(v) for i, v in enumerate(a.values)}
    sets = sorted(set(s.clip_sets.values()))
    series = []
    if len(s.axes) == 1:
        for name in sets + (["all clips"] if len(sets) > 1 else []):
            members = [c for c, cs in s.clip_sets.items() if name == "all clips" or cs == name]
            ys = [_contact_y(p.of(members)) if s.objective == CONTACT else float(sum(p.clips[c] for c in members))
                  for p in s.points]
            series.append((f"{name} ({len(members)} clips)", [xpos[p.values[a.name]] for p in s.points], ys))
    else:
        b = s.axes[1]
        for v in b.values:
            pts = [p for p in s.points if p.values[b.name] == v]
            series.append((f"{b.name} = {format_value(v)}", [xpos[p.values[a.name]] for p in pts],
                           [_contact_y(p.block) if s.objective == CONTACT else float(p.correct) for p in pts]))
    return a.name, series, ([str(v) for v in a.values] if categorical else None)


def _contact_y(block: dict) -> float:
    return block["balanced_accuracy"] or 0.0


def y_axis(s: Sweep) -> tuple[str, float, list[float]]:
    """The plot's y: its name, its top, its gridlines."""
    if s.objective == CONTACT:
        return "balanced accuracy", 1.0, [i / 5 for i in range(6)]
    total = max(len(s.clip_sets), 1)
    return "clips correct", float(total), [float(v) for v in range(0, total + 1, max(1, total // 6))]


def plot_png(s: Sweep, path: Path, size: tuple[int, int] = (960, 560)) -> Path:
    """Clips correct against the swept value, axes labelled, one line per clip set."""
    import cv2
    from pipeline.atomic import atomic_path
    xname, series, ticks = plot_series(s)
    W, H = size
    left, right, top, bottom = 80, 250, 50, 70
    img = np.full((H, W, 3), 255, np.uint8)
    xs = [x for _, sx, _ in series for x in sx]
    x0, x1 = min(xs), max(xs)
    if x1 == x0:
        x0, x1 = x0 - 0.5, x1 + 0.5
    yname, total, gridlines = y_axis(s)
    font = cv2.FONT_HERSHEY_SIMPLEX

    def px(x: float, y: float) -> tuple[int, int]:
        return (int(round(left + (x - x0) / (x1 - x0) * (W - left - right))),
                int(round(H - bottom - y / total * (H - top - bottom))))

    for yv in gridlines:
        p, q = px(x0, yv), px(x1, yv)
        cv2.line(img, p, q, (228, 228, 228), 1, cv2.LINE_AA)
        cv2.putText(img, f"{yv:g}", (left - 30, p[1] + 5), font, 0.45, (60, 60, 60), 1, cv2.LINE_AA)
    tick_values = list(range(len(ticks))) if ticks else list(np.linspace(x0, x1, 6))
    for i, xv in enumerate(tick_values):
        p = px(xv, 0)
        cv2.line(img, p, (p[0], p[1] + 5), (60, 60, 60), 1)
        text = ticks[i] if ticks else f"{xv:g}" if abs(xv) >= 1e-9 else "0"
        cv2.putText(img, text, (p[0] - 14, p[1] + 22), font, 0.45, (60, 60, 60), 1, cv2.LINE_AA)
    cv2.line(img, px(x0, 0), px(x1, 0), (0, 0, 0), 1)
    cv2.line(img, px(x0, 0), px(x0, total), (0, 0, 0), 1)
    base = getattr(s.base, xname)
    if not isinstance(base, str) or ticks:
        bx = px(ticks.index(base) if ticks else base, 0)[0]
        cv2.line(img, (bx, top), (bx, H - bottom), (150, 150, 150), 1, cv2.LINE_AA)
        near_right = bx > W - right - 40
        cv2.putText(img, "base", (bx - 34 if near_right else bx + 4, top + 14), font, 0.4, (120, 120, 120), 1,
                    cv2.LINE_AA)
    cv2.putText(img, xname, (left + (W - left - right) // 2 - 5 * len(xname), H - 20), font, 0.55,
                (0, 0, 0), 1, cv2.LINE_AA)
    label = np.full((24, 200, 3), 255, np.uint8)
    cv2.putText(label, yname, (4, 17), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    rotated = cv2.rotate(label, cv2.ROTATE_90_COUNTERCLOCKWISE)
    y = top + (H - top - bottom) // 2 - 100
    img[y:y + 200, 8:32] = rotated
    cv2.putText(img, f"collabviz sweep: {' x '.join(a.name for a in s.axes)}", (left, 30), font, 0.6,
                (0, 0, 0), 1, cv2.LINE_AA)
    for k, (name, sx, sy) in enumerate(series):
        colour = COLOURS_BGR[k % len(COLOURS_BGR)]
        lift = (k - (len(series) - 1) / 2) * 3  # pixels: equal lines stay side by side, not hidden
        pts = np.array([(px(x, y)[0], px(x, y)[1] - lift) for x, y in zip(sx, sy)], np.int32)
        cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, tuple(int(c) for c in p), 3, colour, -1, cv2.LINE_AA)
        ly = top + 10 + 22 * k
        cv2.line(img, (W - right + 15, ly), (W - right + 40, ly), colour, 2, cv2.LINE_AA)
        cv2.putText(img, name[:28], (W - right + 46, ly + 5), font, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    path = Path(path)
    with atomic_path(path) as tmp:
        ok, data = cv2.imencode(".png", img)
        if not ok:
            raise OSError(f"{path}: could not encode the plot")
        Path(tmp).write_bytes(data.tobytes())
    return path
