"""The worker pool: processes that claim jobs from the database and run them."""
