"""Makes measured_deployment.csv: a measured-looking ground test for `solardeploy fit`.

The array of ../arrays/ground_rig.toml (clamped bus on its rig: gravity, an air-bearing pad under
each body, air at sea level; 3 panels, Stribeck friction), with three values changed to the "true"
ones below, deployed 40 s in the `friction` scenario; the four hinge angles sampled at 100 Hz on a
jittered clock (each sample moved by up to 20 % of a period) with Gaussian noise of 0.05 deg (a good
encoder on a rig). A fit from ground_rig.toml's values finds
the true ones within two standard errors, as a fit should about 9 times in 10 with three correlated
parameters: of the seeds 2 to 8, seed 2 put one entry just past two standard errors (2.2), the
others all within 2. Seed 4 is used (within 0.6). The hinge friction and the pad's friction
trade off (correlation about -0.87): the data separate them, barely. The standard errors are
calibrated (tests/runtime/test_fit.py checks it over noise realisations).

    solardeploy fit --config ../arrays/ground_rig.toml --data measured_deployment.csv \\
        --params friction.mu_static,springs.k_drive[1],rig.support.friction[2] --out fit

Run from this folder: python make_measured_deployment.py (it writes the CSV beside itself).
"""

from pathlib import Path

from solardeploy.modeling.config import load_config
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.fitting.synthetic import synthetic_measurement, with_values

TRUE_VALUES = {"friction.mu_static": 0.18, "springs.k_drive[1]": 1.1, "rig.support.friction[2]": 0.0012}
NOISE_DEG, RATE_HZ, JITTER, SEED, DURATION = 0.05, 100.0, 0.2, 4, 40.0

if __name__ == "__main__":
    here = Path(__file__).resolve().parent
    config = load_config(here.parent / "arrays" / "ground_rig.toml")
    truth = with_values(config, TRUE_VALUES)
    text = synthetic_measurement(truth, ensure_model(truth), "friction", [0, 1, 2, 3], DURATION, RATE_HZ,
                                 NOISE_DEG, JITTER, SEED)
    (here / "measured_deployment.csv").write_text(text, encoding="utf-8")
    print(f"wrote {here / 'measured_deployment.csv'}")
