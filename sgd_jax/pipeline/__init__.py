"""What turns trajectory sets into figures and policies: stages computed once per (set, settings) and reused
(:mod:`.stages`: BC, V_hat, sub-goal models) and curves, training runs read back as mean +- std over seeds
(:mod:`.curves`). The figure runners in ``experiments/`` use them.

Importing this package does nothing.
"""
