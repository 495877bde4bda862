"""Put the repository root on sys.path so ``import humanmodel_addon`` works from a checkout."""
import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))
