"""Monte Carlo deployment analysis: dispersions, runs on Dask (or serially), statistics, margins."""
