"""Running trials (S36, S38): the launcher and the study, config validation, run identity, locks,
the local pool and submitit, stop signals, progress lines, the command-line helpers. Imports
srlvic.core and srlvic.agents below it, never srlvic.tools (D-ARCH-8)."""
