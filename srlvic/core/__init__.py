"""One trial (S16-S37): the gate, the episode loop, the replay buffers, the training state that is
the checkpoint, the offline stage, the trainer, the final test and the probe, and the records they
write. Imports srlvic.agents below it, never srlvic.run or srlvic.tools (D-ARCH-8)."""
