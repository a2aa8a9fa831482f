"""Reports from run records (S27-S32): load -> metrics -> figures -> report.

Reads run directories only; imports nothing from srlvic/, tasks/ or experiments/.
"""
