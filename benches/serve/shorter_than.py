"""Compares two durations: `python3 shorter_than.py A B` exits 0 when A < B,
1 otherwise (seconds, decimals allowed)."""
import sys

sys.exit(float(sys.argv[1]) >= float(sys.argv[2]))
