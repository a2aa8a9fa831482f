"""Entry point of `python -m srlvic.generalise`. The command, its code and its help text, is
srlvic/tools/generalise.py (D-ARCH-8)."""

from srlvic.tools.generalise import run

if __name__ == "__main__":
    run()
