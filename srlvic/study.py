"""Entry point of `python -m srlvic.study`. The command, its code and its help text, is
srlvic/run/study.py (D-ARCH-8)."""

from srlvic.run.study import run

if __name__ == "__main__":
    run()
