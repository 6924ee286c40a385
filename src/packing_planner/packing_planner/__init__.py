"""Sequence and placement planning for irregular object packing."""
