"""Preprocess stage: object isolation, depth-coverage filter, three-level masks, 2D features."""
