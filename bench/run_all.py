"""Run every benchmark of bench/ in turn (each prints its own table)."""
import pathlib
import subprocess
import sys

HERE = pathlib.Path(__file__).parent
for script in sorted(HERE.glob("bench_*.py")):
    print(f"\n=== {script.name} ===", flush=True)
    subprocess.run([sys.executable, str(script)], check=False)
