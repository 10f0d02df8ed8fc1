"""The sections of ``solardeploy bench``, by name (a light module: the command line lists them)."""

BENCH_SECTIONS = ("derivation", "generation", "c_speed", "simulation", "tuning", "fmu", "montecarlo", "scale")
