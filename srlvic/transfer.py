"""Entry point of `python -m srlvic.transfer`. The command, its code and its help text, is
srlvic/tools/transfer.py (D-ARCH-8)."""

from srlvic.tools.transfer import run

if __name__ == "__main__":
    run()
