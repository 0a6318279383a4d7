"""The summary table printed after planning (rich)."""

from __future__ import annotations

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
    table.add_row("local fixes", "; ".join(f"cell {f['cell']}: {f['action']}"
                                           for f in document["fixes"]) or "none")
    table.add_row("rejected cells", "; ".join(r["detail"] for r in document["rejected"])
                  or "none")
    if ver:
        table.add_row("coverage", f"{ver['coverage']:.2%} (every point ray-tested)")
        table.add_row("verification", "passed" if ver["passed"] else
                      "FAILED: " + "; ".join(f["message"] for f in ver["failures"][:3]))
    if poses:
        gsd = [document["inputs"]["planner"]["max_gsd_m"] - p["margins"]["P3"] for p in poses]
        angle = [document["inputs"]["planner"]["max_view_angle_rad"] - p["margins"]["P2"]
                 for p in poses]
        table.add_row("worst resolution", f"{max(gsd) * 1e3:.3f} mm/px")
        table.add_row("worst view angle", f"{np.degrees(max(angle)):.1f} deg")
    table.add_row("path length", f"{document['path']['length_m']:.1f} m")
    if document["tour"]["straight_line_ordered_path_m"] is not None:
        table.add_row("thesis order (straight lines)",
                      f"{document['tour']['straight_line_ordered_path_m']:.1f} m")
    table.add_row("estimated flight time", f"{document['path']['flight_time_s']:.0f} s")
    times = document["times_s"]
    table.add_row("times", ", ".join(f"{k} {v:.3f} s" for k, v in times.items()))
    return table


def print_summary(document: dict, console: Console | None = None) -> None:
    """Print the summary table (to ``console`` or stdout)."""
    (console or Console()).print(summary_table(document))
