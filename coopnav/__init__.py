"""coopnav: cooperative UUV/USV navigation as a distributed system."""

from pathlib import Path

__version__ = "0.1.0"

#: Repository root (the project is installed editable; schemas/ and deploy/ live here).
ROOT = Path(__file__).resolve().parents[1]
SCHEMA_DIR = ROOT / "schemas"
DEPLOY_DIR = ROOT / "deploy"
