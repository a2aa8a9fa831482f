"""Entry point of `python -m srlvic.export`. The command, its code and its help text, is
srlvic/tools/export.py (D-ARCH-8)."""

from srlvic.tools.export import run

if __name__ == "__main__":
    run()
