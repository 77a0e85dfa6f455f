"""Source files past 700 lines before their #[cfg(test)] module: a file
that long holds more than one concern (ARCHITECTURE.md)."""
import os, subprocess, sys
LIMIT = 700
files = subprocess.check_output(["git", "ls-files", "*.rs"], text=True).split()
long = []
for f in files:
    if "/tests/" in f or "/benches/" in f or "/examples/" in f or "/fuzz" in f:
        continue
    n = 0
    with open(f) as text:
        for line in text:
            if line.startswith("#[cfg(test)]"):
                break
            n += 1
    if n > LIMIT:
        long.append((n, f))
for n, f in sorted(long, reverse=True):
    print(f"{f}: {n} lines before its tests (limit {LIMIT})")
sys.exit(1 if long else 0)
