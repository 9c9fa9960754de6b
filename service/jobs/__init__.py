"""The job queue on the application database, and worker heartbeats."""
