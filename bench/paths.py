"""Where the bench finds the repository and its sample characters (read in place)."""

from pathlib import Path

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
SAMPLES = REPO / "sample_assets"
