"""Approach planning: bring the hand from above the object to its pre-grasp without disturbing it."""
