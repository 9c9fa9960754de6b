"""Training trials: labelled captures a marker set's models learn from."""
