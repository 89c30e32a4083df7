"""Persistence: SQLAlchemy models, Alembic migrations, blob storage, and the operations on them
(accounts, uploads, the run lifecycle) that the API and the workers share."""
