"""Revisions of a capture's labelling: corrections, restores, reviews and promotion to training."""
