"""Numerical and process helpers shared by every layer (no physics)."""
