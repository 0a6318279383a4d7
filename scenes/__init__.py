"""Seeded demo scenes: synthetic sites with known answers (where the object is, what blocks it).

A package of its own, depending on nothing of ours, so that the planner, the renderer and the
tests can use a scene without pulling in the simulated vehicle (``sim/``) or each other.
"""
