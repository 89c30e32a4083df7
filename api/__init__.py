"""The HTTP API (FastAPI): a thin adapter over services/."""
