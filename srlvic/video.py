"""Entry point of `python -m srlvic.video`. The command, its code and its help text, is
srlvic/tools/video.py (D-ARCH-8)."""

from srlvic.tools.video import run

if __name__ == "__main__":
    run()
