"""VIMA-Bench-style objects (shapes, bases) and procedural textures, generated in code."""
