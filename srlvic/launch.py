"""Entry point of `python -m srlvic.launch`. The command, its code and its help text, is
srlvic/run/launch.py (D-ARCH-8)."""

from srlvic.run.launch import run

if __name__ == "__main__":
    run()
