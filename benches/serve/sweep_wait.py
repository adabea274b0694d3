"""How long an abandoned episode may take to go: `python3 sweep_wait.py TTL
SWEEP` prints TTL + SWEEP + 1 (the TTL, one sweep and one second)."""
import sys

print(float(sys.argv[1]) + float(sys.argv[2]) + 1)
