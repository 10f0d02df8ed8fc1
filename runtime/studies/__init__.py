"""Use-cases: what a user asks solardeploy to do, each a function of a typed request returning a
typed result (simulate into a folder, a Monte Carlo study, a report). The command line parses
into these requests and prints their results; the Python API is these functions."""
