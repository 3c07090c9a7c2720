"""The plumbing every layer shares, apart from the domain code: a run's spec (``spec``) and the version of its code
(``runcode``), atomic writes (``atomic``), checksums (``checksums``), checkpoints (``checkpoint``), the writer's lock
(``runlock``), deferred interrupts (``interrupts``), a saved model's class check (``runcheck``), torch threads
(``threads``) and precision (``precision``), the command line's bounds (``limits``) and the process pool (``pool``).
"""
