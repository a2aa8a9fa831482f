"""srlvic: the learners, one trial, the runs and the post-hoc tools, in rooms by layer (D-ARCH-8).

    agents/  the learners (S16-S19): SAC, Q_risk, the recovery policy, their updates
    core/    one trial: the gate, the episode loop, the buffers, the checkpointed state, the
             offline stage, the trainer, the final test and the probe, the records it writes
    run/     running trials: the launcher and the study, validation, identity, locks, pools,
             signals, progress lines, the command-line helpers
    tools/   post-hoc tools on a trial directory: evaluate, probe, export, video, generalise,
             transfer, safety_audit

Imports go down only, tools -> run -> core -> agents (tests/test_architecture.py). The modules
directly in srlvic/ are the commands' entry points (`python -m srlvic.launch`, ...), one line each.
"""
