"""Sequence and placement policies behind two small interfaces, freely combinable."""
