"""`python -m services.cli …` runs `grip …`."""

from services.cli.main import app

app()
