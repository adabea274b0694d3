"""Seconds between two times, one decimal: `python3 elapsed.py T0 T1` prints
T1 - T0 (both as `date +%s.%N` gives them)."""
import sys

print(f"{float(sys.argv[2]) - float(sys.argv[1]):.1f}")
