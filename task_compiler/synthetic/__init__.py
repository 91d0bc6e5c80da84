"""Synthetic files in the exact formats of the licence-gated and external data the compiler reads
(GRAB sequences, MANO models, GrabNet predictions; DAPG, D4RL and Minari files), for tests and
benchmarks. Every file they write is labelled synthetic and holds made-up values: none of it is,
or stands in for, the real data."""
