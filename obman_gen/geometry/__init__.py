"""Geometry shared by every stage: arrays in, arrays out, no stage's data types (layer 0)."""
