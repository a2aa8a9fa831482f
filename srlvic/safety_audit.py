"""Entry point of `python -m srlvic.safety_audit`. The command, its code and its help text, is
srlvic/tools/safety_audit.py (D-ARCH-8)."""

from srlvic.tools.safety_audit import run

if __name__ == "__main__":
    run()
