"""Uploaded and produced files, content-addressed by sha256 and stored in the database."""
