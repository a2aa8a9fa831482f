"""Entry point of `python -m srlvic.probe`. The command, its code and its help text, is
srlvic/tools/probe.py (D-ARCH-8)."""

from srlvic.tools.probe import run

if __name__ == "__main__":
    run()
