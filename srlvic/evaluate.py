"""Entry point of `python -m srlvic.evaluate`. The command, its code and its help text, is
srlvic/tools/evaluate.py (D-ARCH-8)."""

from srlvic.tools.evaluate import run

if __name__ == "__main__":
    run()
