"""The summary table printed after planning (rich)."""

from __future__ import annotations

from collections import Counter

import numpy as np
from rich.console import Console
from rich.table import Table


def summary_table(document: dict) -> Table:
    """A two-column table of the plan's headline numbers, from plan.json's content."""
    table = Table(title="plan-mission", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    poses = document["poses"]
    ver = document.get("verification", {})
    table.add_row("cells", str(len(document["cells"])))
    table.add_row("poses (images)", str(len(poses)))
    table.add_row("local fixes", f"{len(document['fixes'])} (table below)"
                  if document["fixes"] else "none")
    table.add_row("rejected cells", f"{len(document['rejected'])}, "
                  f"{sum(r['uncovered_area_m2'] for r in document['rejected']):.2f} m^2 "
                  "(table below)" if document["rejected"] else "none")
    if ver:
        table.add_row("coverage", f"{ver['coverage']:.2%} +- {ver['coverage_error']:.2%} "
                      f"({ver['tested_points']:,} plane points ray-tested, 99.9 % confidence)")
        table.add_row("verification", "passed" if ver["passed"] else
                      "FAILED: " + "; ".join(f["message"] for f in ver["failures"][:3]))
    if poses:
        gsd = [document["inputs"]["planner"]["max_gsd_m"] - p["margins"]["P3"] for p in poses]
        angle = [document["inputs"]["planner"]["max_view_angle_rad"] - p["margins"]["P2"]
                 for p in poses]
        table.add_row("worst resolution", f"{max(gsd) * 1e3:.3f} mm/px")
        table.add_row("worst view angle", f"{np.degrees(max(angle)):.1f} deg")
    hover = document.get("hover")
    if hover and poses:
        table.add_row("capture tolerance", _tolerance_text(hover, len(poses)))
    table.add_row("path length", f"{document['path']['length_m']:.1f} m")
    if document["tour"]["straight_line_ordered_path_m"] is not None:
        table.add_row("thesis order (straight lines)",
                      f"{document['tour']['straight_line_ordered_path_m']:.1f} m")
    table.add_row("estimated flight time", f"{document['path']['flight_time_s']:.0f} s")
    times = document["times_s"]
    table.add_row("times", ", ".join(f"{k} {v:.3f} s" for k, v in times.items()))
    return table


def _tolerance_text(hover: dict, images: int) -> str:
    """The captures' tolerances and worst-direction radii against the hover margin,
    naming the poses it puts at risk (plan.json ``hover.below``, with their radius)."""
    text = (f"min {hover['tolerance_min_m']:.3f} m, median "
            f"{hover['tolerance_median_m']:.3f} m")
    if hover.get("radius_min_m") is not None:
        text += (f" (worst direction {hover['radius_min_m']:.3f} / "
                 f"{hover['radius_median_m']:.3f} m)")
    text += "; "
    below = hover["below"]
    if hover["margin_m"] <= 0:
        return text + "no hover margin required"
    if not below:
        return text + f"all hold the hover margin {hover['margin_m']:.2f} m"
    shown = ", ".join(f"{b['pose']} ({b.get('radius_m', b['tolerance_m']):.3f} m)"
                      for b in below[:6])
    more = f" and {len(below) - 6} more" if len(below) > 6 else ""
    return (text + f"{len(below)} of {images} below the hover margin "
            f"{hover['margin_m']:.2f} m in the worst direction: poses {shown}{more}")


def ladder_table(document: dict) -> Table | None:
    """One row per cell the repair ladder touched (a fix tried, a tilted view, a
    rejection): the rungs tried, the images placed by each, and what still fails
    (constraint, best margin, uncovered area); None if none."""
    touched = sorted({f["cell"] for f in document["fixes"]}
                     | {r["cell"] for r in document["rejected"]}
                     | {p["cell"] for p in document["poses"]
                        if not p["ladder"].startswith("square-on")})
    if not touched:
        return None
    poses = document["poses"]
    table = Table(title="repair ladder, per cell")
    for name in ("cell", "tried", "images placed", "still failing"):
        table.add_column(name, justify="right" if name == "cell" else "left")
    for cell in touched:
        tried = Counter(f["action"] for f in document["fixes"] if f["cell"] == cell)
        if any(p["cell"] == cell and p["ladder"].startswith("tilt") for p in poses):
            tried["tilt and move"] += 1
        placed = Counter(p["ladder"] for p in document["poses"] if p["cell"] == cell)
        failing = [f"{r['constraint']} best margin {r['margin']:.3g}, "
                   f"{r['uncovered_area_m2']:.2f} m^2" if r["margin"] is not None
                   else f"{r['constraint']}, {r['uncovered_area_m2']:.2f} m^2"
                   for r in document["rejected"] if r["cell"] == cell]
        table.add_row(str(cell), ", ".join(f"{k} x{v}" for k, v in tried.items()),
                      ", ".join(f"{v} {k.split(' (')[0]}" for k, v in placed.items()) or "0",
                      "; ".join(failing) or "-")
    return table


def print_summary(document: dict, console: Console | None = None) -> None:
    """Print the summary table and the repair ladder's (to ``console`` or stdout)."""
    console = console or Console()
    console.print(summary_table(document))
    ladder = ladder_table(document)
    if ladder is not None:
        console.print(ladder)
