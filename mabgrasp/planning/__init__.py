"""The planning loop: the anytime planner, its fused numba paths, results, verification."""
