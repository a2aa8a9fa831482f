"""Post-hoc tools on a trial directory (S29, S30, S33, S34): evaluate, probe, export, video and its
renderer, generalise, transfer, safety_audit. The top room: imports srlvic.run, srlvic.core and
srlvic.agents; nothing imports it but the command shims in srlvic/ (D-ARCH-8)."""
