"""KiB to MiB, one decimal: `python3 kib_to_mib.py KIB` prints KIB / 1024
(VmRSS and VmHWM come in KiB from /proc/PID/status)."""
import sys

print(f"{int(sys.argv[1]) / 1024:.1f}")
