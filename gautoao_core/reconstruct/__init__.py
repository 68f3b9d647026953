"""Reconstruct stage: Gaussians in the end-effector frame with lifted CLIP and DINO features."""
