"""The ``cosim run``, ``cosim list`` and ``cosim sweep`` front ends (in-process through cosim.cli.main)."""
import json
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.scenario import bundled_scenarios

ROOT = Path(__file__).resolve().parents[1]
needs_fmus = pytest.mark.skipif(not (ROOT / "fmus" / "alip_model.fmu").is_file(), reason="FMUs not built")


@pytest.mark.parametrize("command", ["run", "list", "sweep", "verify", "bench"])
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert "usage: cosim" in capsys.readouterr().out


def test_list_shows_every_bundled_scenario_on_one_line(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == [p.stem for p in bundled_scenarios()]
    assert all(len(ln.split(None, 1)) == 2 for ln in lines)  # every scenario has a description


@needs_fmus
def test_run_prints_metrics_and_writes_the_folder(tmp_path, capsys):
    out = tmp_path / "r"
    status = main(["run", "alip_closed_loop_flat", "--set", "stop_time=1.0", "--no-plots", "--no-progress",
                   "--out", str(out)])
    text = capsys.readouterr().out
    assert status == 0
    assert f"results: {out}" in text
    assert json.loads((out / "metrics.json").read_text())["stop_reason"] == "stop_time reached"
    assert not (out / "plots").exists()


@needs_fmus
def test_run_with_a_bad_override_is_a_user_error(capsys):
    assert main(["run", "alip_closed_loop_flat", "--set", "controller.nosuch=1", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "components.controller.parameters.nosuch" in err and "has no variable 'nosuch'" in err


@needs_fmus
def test_sweep_prints_a_table_and_resumes(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'[sweep]\nbase = "{ROOT / "cosim/scenarios/alip_closed_loop_flat.toml"}"\n'
                     'set = { "scenario.stop_time" = 1.0 }\n[[sweep.runs]]\n"controller.v_x_des" = 0.1\n'
                     '[[sweep.runs]]\n"controller.v_x_des" = 0.2\n')
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--workers", "1", "--no-progress"]) == 0
    assert "2 ran, 0 skipped" in capsys.readouterr().out
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    assert "0 ran, 2 skipped" in capsys.readouterr().out
    rows = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert [r["controller.v_x_des"] for r in rows] == [0.1, 0.2]


@needs_fmus
def test_a_malformed_sweep_names_the_key(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_text('[sweep]\nbase = "alip_closed_loop_flat"\n[sweep.grid]\n"controller.v_x_des" = 0.1\n')
    assert main(["sweep", str(sweep), "--no-progress"]) == 2
    assert "key 'sweep.grid.controller.v_x_des': expected a non-empty array" in capsys.readouterr().err
