"""Objects stage: mesh loading and repair, convex decomposition, mass properties."""
