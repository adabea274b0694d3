"""How often the server sweeps expired episodes for a TTL:
`python3 sweep_interval.py TTL` prints TTL / 10 seconds, at least 1 and at
most 30."""
import sys

t = int(sys.argv[1])
print(min(max(t / 10, 1), 30))
