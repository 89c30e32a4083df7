"""The one settings object of the platform; every field is read from GRIP_<NAME>."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic_settings import BaseSettings, SettingsConfigDict

ROOT = Path(__file__).resolve().parent.parent


class Settings(BaseSettings):
    """Runtime configuration (environment variables with the GRIP_ prefix)."""

    model_config = SettingsConfigDict(env_prefix="GRIP_", extra="ignore")

    var_dir: Path = ROOT / "var"
    weights_dir: Path = ROOT / "services" / "weights"
    torch_threads: int = 0  # 0: torch's default
    fps: float = 60.0


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings (read once)."""
    return Settings()
