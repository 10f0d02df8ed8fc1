"""Nothing silently cut or accepted: the physical checks at every door that takes p (the Python
API, the C core, tuning), lists never cut to a smaller structure whatever the options' order,
clear messages (a scenario left out, a budget met, an indexed --set on a scalar key), and a
device error during a write reported in one line. Each case failed on the code before it."""

from __future__ import annotations

import ctypes
import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from solardeploy.cli import main
from solardeploy.modeling.config import ConfigError, load_config, load_config_for
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.integrate import simulate
from solardeploy.runtime.native.simulation_library import double_pointer, simulation_library
from solardeploy.runtime.run_folder import RunFolderError, read_run
from solardeploy.runtime.scenarios import SCENARIOS, initial_state, scenario_parameters
from solardeploy.runtime.tuning.graph import ClosedLoop
from solardeploy.runtime.tuning.spec import TuningSpec
from solardeploy.tests.conftest import solardeploy_cli

FREE = ("simulate", "--scenario", "free", "--no-plots")
#: (entry of p, a value the configuration refuses, the words of the refusal)
NON_PHYSICAL = [
    ("panel.mass[0]", -1.0, "panel.mass[0] = -1.0: must be > 0"),
    ("yoke.mass", 0.0, "yoke.mass = 0.0: must be > 0"),
    ("latch.k", -2e4, "latch.k = -20000.0: must be >= 0"),
    ("friction.mu_static", -0.2, "friction.mu_static = -0.2: must be >= 0"),
    ("friction.preload", -10.0, "friction.preload = -10.0: must be >= 0"),
    ("bus.inertia[1,1]", -650.0, "bus.inertia = "),
    ("panel.inertia[1,0,1]", 0.5, "panel.inertia[1,0,1] = 0.5: must equal panel.inertia[1,1,0]"),
    ("latch.x1_offset", 0.0, "latch.x1_offset = 0.0: must be < latch.x2_offset"),
]


@pytest.fixture(scope="module")
def nominal():
    cfg = load_config()
    model = ensure_model(cfg)
    return cfg, model, scenario_parameters(cfg, model, SCENARIOS["friction"])


def test_a_tree_older_than_the_schema_is_refused_not_run_without_the_new_key(nominal, monkeypatch):
    """A key the schema puts in p that the model's manifest lacks (modeling/ changed, the tree not
    regenerated) would be dropped silently: p is refused, naming the key and the fix."""
    from solardeploy.modeling import schema
    from solardeploy.runtime import model_store

    cfg, model, _ = nominal
    assert model_store.parameter_vector(cfg, model).shape == (len(model.parameter_names),)
    newer = (*schema.parameter_names(cfg.model_spec), "springs.hardening[0]")
    monkeypatch.setattr(model_store, "parameter_names", lambda *args: newer)
    stale = r"lacks springs\.hardening\[0\].*solardeploy generate"
    with pytest.raises(model_store.StaleModelError, match=stale):
        model_store.parameter_vector(cfg, model)


@pytest.mark.parametrize(("name", "value", "named"), NON_PHYSICAL)
def test_the_python_api_refuses_a_non_physical_p_by_name(nominal, name, value, named):
    cfg, model, p0 = nominal
    p = p0.copy()
    p[model.parameter_position(name)] = value
    with pytest.raises(ValueError, match="parameter " + named.replace("[", r"\[").replace("]", r"\]")
                       .replace(".", r"\.")):
        simulate(model, p, initial_state(cfg, model), 1.0, "none")


@pytest.mark.parametrize(("name", "value", "named"), NON_PHYSICAL)
def test_the_c_core_refuses_a_non_physical_p_by_name(nominal, name, value, named):
    """create and set_parameters apply the same table (the C side of modeling/physical_checks.py)."""
    cfg, model, p0 = nominal
    library = simulation_library(model)
    p = p0.copy()
    p[model.parameter_position(name)] = value
    opts = library.options_type()
    library.symbol("options_default")(ctypes.byref(opts))
    handle, msg = ctypes.c_void_p(), ctypes.create_string_buffer(300)
    x0 = initial_state(cfg, model)
    assert library.symbol("create")(double_pointer(p), double_pointer(x0), ctypes.byref(opts),
                                    ctypes.byref(handle), msg, 300) != 0
    assert f"parameter {name.split('[')[0]}" in msg.value.decode()
    assert library.symbol("create")(double_pointer(p0), double_pointer(x0), ctypes.byref(opts),
                                    ctypes.byref(handle), msg, 300) == 0
    try:
        assert library.symbol("set_parameters")(handle, double_pointer(p)) != 0
        text = library.symbol("message")(handle).decode()
        assert text.startswith("set_parameters: parameter ") and name.split("[")[0] in text
        assert library.symbol("set_parameters")(handle, double_pointer(p0)) == 0  # still usable
    finally:
        library.symbol("free")(handle)


def test_the_frictionless_p_of_every_law_is_physical():
    """The scenarios without friction zero the law's coefficients (LuGre's sigma0 too): that p passes."""
    for law in ("stribeck", "lugre", "torque"):
        cfg = load_config_for(friction_law=law)
        model = ensure_model(cfg)
        assert model.parameter_problem(scenario_parameters(cfg, model, SCENARIOS["free"]).tolist()) is None


def test_tuning_refuses_bounds_that_reach_a_non_physical_p():
    cfg = load_config()
    ensure_model(cfg)
    spec = TuningSpec(objective="mechanism", params=("springs.k_drive", "friction.preload"),
                      bounds={"springs.k_drive": (0.1, 1.0), "friction.preload": (-50.0, 200.0)},
                      duration=1.0, w_load=1.0)
    with pytest.raises(ConfigError, match=r"tuning\.bounds\.friction\.preload = \[-50\.0, 200\.0\]: the lower "
                                          r"bound is not physical \(parameter friction\.preload = -50\.0"):
        ClosedLoop(cfg, spec, compiled=False)


# ----------------------------------------------------------------------------- lists never cut
@pytest.mark.parametrize("order", ["panels first", "set first"])
def test_a_list_longer_than_the_structure_is_refused_whatever_the_order(order):
    sets = ["springs.k_drive=[0.1, 0.2, 0.3, 0.4]"]
    with pytest.raises(ConfigError, match=r"springs\.k_drive = \[0\.1, 0\.2, 0\.3, 0\.4\]: must be .*a list of "
                                          r"2 entries.*; 4 given"):
        if order == "panels first":
            load_config_for(panels=1, sets=sets)
        else:
            load_config_for(sets=sets, panels=1)


def test_an_invalid_last_entry_is_not_dropped_by_the_panel_count():
    with pytest.raises(ConfigError, match=r"hinges\.deployed_angle .*a list of 3 entries.*; 4 given"):
        load_config_for(panels=2, sets=["hinges.deployed_angle=[1.5708, 3.1416, 3.1416, 1.0]"])


def test_a_file_list_longer_than_the_panel_count_is_refused_naming_both_lengths(tmp_path):
    path = tmp_path / "four.toml"
    path.write_text("[springs]\nk_drive = [0.3, 0.3, 0.3, 0.5]\n")
    with pytest.raises(ConfigError, match=r"springs\.k_drive \(given in .*four\.toml\) has 4 entries, more "
                                          r"than the 2 of the structure --panels asks for"):
        load_config_for(path, panels=1)
    assert load_config_for(path, panels=5).springs.k_drive[:4] == (0.3, 0.3, 0.3, 0.5)  # extended, not cut


def test_an_indexed_set_on_a_scalar_key_addresses_that_hinge():
    cfg = load_config_for(sets=["springs.k_drive[0]=0.5"], panels=4)
    assert cfg.springs.k_drive == (0.5, 0.3, 0.3, 0.3, 0.3)
    with pytest.raises(ConfigError, match=r"springs\.k_drive\[9\]: no such entry"):
        load_config_for(sets=["springs.k_drive[9]=0.5"])


def test_a_non_symmetric_inertia_is_named_in_plain_numbers():
    with pytest.raises(ConfigError) as info:
        load_config_for(sets=["bus.inertia=[[1, 2, 0], [0, 1, 0], [0, 0, 1]]"])
    assert str(info.value) == "bus.inertia[0,1] = 2.0: must equal bus.inertia[1,0] = 0.0 (symmetric)"


def test_config_takes_set_and_validates_it(tmp_path, capsys):
    (tmp_path / "a.toml").write_text("[panel]\ncount = 2\n")
    assert main(["config", str(tmp_path / "a.toml"), "--set", "springs.k_drive=0.4"]) == 0
    assert "--set springs.k_drive=0.4: valid (a 2-panel solar array" in capsys.readouterr().out
    assert main(["config", str(tmp_path / "a.toml"), "--set", "springs.k_drive=-1"]) == 2
    assert "springs.k_drive = -1: must be >= 0" in capsys.readouterr().err


# ----------------------------------------------------------------------------- messages
def test_a_scenario_the_clamped_bus_cannot_run_is_named_when_left_out(tmp_path, capsys):
    path = tmp_path / "rig.toml"
    path.write_text('[bus]\nfixed = true\n[scenario]\nduration = 2.0\n[[scenario.extra]]\nname = "mine"\n'
                    'friction = true\ncontrol = "fuzzy"\n')
    assert main(["simulate", "--config", str(path), "--no-plots", "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert ("scenario 'mine' is left out of the default run: scenario 'mine' uses attitude control (fuzzy)"
            in err)
    assert "mine" not in json.loads((tmp_path / "out" / "summary.json").read_text())["scenarios"]


def test_a_wall_budget_shorter_than_the_refresh_stops_the_scenario(tmp_path, capsys):
    """The budget was polled every 0.2 s, so --max-wall 0.01 let a 0.1 s scenario finish."""
    code = main(["simulate", "--scenario", "friction", "--no-plots", "--max-wall", "0.01", "--out",
                 str(tmp_path / "out")])
    assert code == 1
    out = capsys.readouterr().out
    assert "[friction] FAILED" in out and "wall-clock budget of 0.01 s exceeded (--max-wall)" in out


def test_an_edited_sweep_definition_is_refused_on_resume_and_left_alone(tmp_path):
    args = ("montecarlo", "--scheduler", "serial", "--runs", "2", "--no-plots", "--out", "mc")
    assert solardeploy_cli(*args, cwd=tmp_path).returncode == 0
    path = tmp_path / "mc" / "sweep.json"
    definition = json.loads(path.read_text())
    definition["options"]["rtol"] = 1e-3  # the digest left as it was
    path.write_text(json.dumps(definition, indent=1))
    edited = path.read_bytes()
    proc = solardeploy_cli(*args, "--resume", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "sweep.json differs from the definition its records carry" in proc.stderr
    assert path.read_bytes() == edited
    assert not (tmp_path / "mc" / "superseded").exists()


# ----------------------------------------------------------------------------- device errors
_FULL_DEVICE = """
import errno, sys
from solardeploy.runtime import folder_files
real = folder_files.Folder.write
def full(self, name, fill):
    def failing(fh):
        fill(fh)
        raise OSError(errno.ENOSPC, "No space left on device")
    return real(self, name, failing if name == sys.argv[1] else fill)
folder_files.Folder.write = full
from solardeploy.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _incomplete(folder: Path) -> None:
    with pytest.raises(RunFolderError, match="interrupted or is still running"):
        read_run(folder)


@pytest.mark.parametrize("name", ["summary.json", "trajectory_free.csv"])
def test_a_full_device_is_one_line_naming_the_file_and_the_folder_stays_incomplete(tmp_path, name):
    proc = subprocess.run([sys.executable, "-c", _FULL_DEVICE, name, *FREE, "--out", "out"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"out/{name}: cannot be written (ENOSPC: No space left on device)" in proc.stderr
    assert not list((tmp_path / "out").glob(".*.tmp"))  # the temporary is gone
    _incomplete(tmp_path / "out")


def test_a_file_size_limit_is_one_line_naming_the_file(tmp_path):
    """``ulimit -f``: the kernel refuses the write past the limit (EFBIG; Python ignores SIGXFSZ)."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))

    proc = subprocess.run([sys.executable, "-m", "solardeploy", *FREE, "--out", "out"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300, preexec_fn=limit)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "out/trajectory_free.csv: cannot be written (EFBIG: File too large)" in proc.stderr
    _incomplete(tmp_path / "out")


def test_tune_refuses_an_out_that_is_a_link_before_the_work(tmp_path, capsys):
    victim = tmp_path / "victim.toml"
    victim.write_text("keep\n")
    (tmp_path / "tuned.toml").symlink_to(victim)
    assert main(["tune", "--max-iter", "1", "--out", str(tmp_path / "tuned.toml")]) == 2
    err = capsys.readouterr().err
    assert "tuned.toml: is a symbolic link, where the tuned TOML of solardeploy belongs" in err
    assert victim.read_text() == "keep\n"
