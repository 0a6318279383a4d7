"""Console entry point `plan-mission` (placeholder until its issue lands)."""

from __future__ import annotations

import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Say plainly that this command does not exist yet."""
    print("plan-mission: not implemented yet", file=sys.stderr)
    return 2
