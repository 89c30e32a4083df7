"""Celery workers: a thin adapter running services.pipeline on queued runs."""
