"""Cron schedules per marker set and the record of their runs."""
