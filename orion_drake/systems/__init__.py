"""Drake systems of orion_drake, one per module."""
