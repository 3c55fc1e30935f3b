"""``missionplanner maps``: the happy path with a picture and the cache, and each bad input → a clear
message on stderr, an exit code ≠ 0, nothing half-written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from test_city import write_city

from missionplanner.cli import build_parser, main, parse_resolution, resolved_settings
from missionplanner.errors import InputError
from missionplanner.settings import DEFAULT


@pytest.fixture()
def city_file(tmp_path):
    return write_city(tmp_path / "three.osm")


def run(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_maps_with_plot_and_cache(city_file, tmp_path, capsys):
    cache = tmp_path / "cache"
    png = tmp_path / "out" / "maps.png"
    argv = ["maps", "--city", str(city_file), "--top", "100", "--resolution", "4,4,10",
            "--cache-dir", str(cache), "--plot", str(png), "--quiet"]
    rc, out, err = run(argv, capsys)
    assert rc == 0, err
    assert "%|" not in err  # --quiet: no progress bar
    assert "3 buildings" in out and "risk" in out and "radio" in out and "noise" in out
    assert "nodes" in out and "miss" in out
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert len([p for p in cache.iterdir() if (p / "meta.json").is_file()]) == 1
    rc, out, _ = run(argv, capsys)
    assert rc == 0 and "hit" in out
    assert not list(tmp_path.rglob("*.tmp"))


def test_no_cache_and_progress_bar_on_stderr(city_file, tmp_path, capsys):
    rc, out, err = run(["maps", "--city", str(city_file), "--top", "100", "--no-cache",
                        "--cache-dir", str(tmp_path / "c")], capsys)
    assert rc == 0 and "off" in out
    assert not (tmp_path / "c").exists()
    # tqdm bars for reading the city and for building the maps, on stderr only
    assert "read " + city_file.name in err and "maps:" in err and "%|" in err
    assert "%|" not in out and "\r" not in out


def test_bbox_option(city_file, tmp_path, capsys):
    rc, out, err = run(["maps", "--city", str(city_file), "--bbox", "8.5000,47.3700,8.5030,47.3727",
                        "--top", "100", "--cache-dir", str(tmp_path / "c"), "--quiet"], capsys)
    assert rc == 0, err
    assert "box W,S,E,N = 8.50" in out


@pytest.mark.parametrize("extra, code, message", [
    (["--bbox", "1,2,3"], 2, "--bbox"),
    (["--bbox", "8.51,47.37,8.50,47.38"], 2, "W < E"),
    (["--bbox", "9.0,48.0,9.01,48.01"], 3, "does not overlap"),
    (["--bbox", "8.50001,47.3721,8.50030,47.3724"], 3, "no buildings"),
    (["--resolution", "0,4,10"], 2, "positive"),
    (["--resolution", "4,4"], 2, "--resolution"),
    (["--resolution", "a,b,c"], 2, "--resolution"),
    (["--top", "-5"], 2, "--top"),
    (["--top", "0"], 2, "--top"),
    (["--plot", "maps.jpg"], 2, ".png"),
])
def test_bad_options(city_file, tmp_path, capsys, extra, code, message):
    rc, out, err = run(["maps", "--city", str(city_file), "--cache-dir", str(tmp_path / "c"), "--quiet",
                        *extra], capsys)
    assert rc == code
    assert message in err and err.startswith("missionplanner maps: error:")
    assert not list(tmp_path.glob("c/*"))                    # nothing half-written


def test_missing_and_malformed_city_files(tmp_path, capsys):
    rc, _, err = run(["maps", "--city", str(tmp_path / "nope.osm"), "--quiet"], capsys)
    assert rc == 2 and "no such file" in err
    bad = tmp_path / "bad.osm"
    bad.write_text("<osm><way id='1'")
    rc, _, err = run(["maps", "--city", str(bad), "--quiet", "--cache-dir", str(tmp_path / "c")], capsys)
    assert rc == 3 and "bad.osm" in err
    assert not list(tmp_path.glob("c/*"))


def test_towers_csv_with_unknown_columns(city_file, tmp_path, capsys):
    csv = tmp_path / "t.csv"
    csv.write_text("a,b,c\n1,2,3\n")
    rc, _, err = run(["maps", "--city", str(city_file), "--towers", str(csv), "--quiet",
                      "--cache-dir", str(tmp_path / "c")], capsys)
    assert rc == 3 and "unknown columns" in err
    rc, _, err = run(["maps", "--city", str(city_file), "--towers", str(tmp_path / "none.csv"), "--quiet",
                      "--cache-dir", str(tmp_path / "c")], capsys)
    assert rc == 2 and "does not exist" in err


def test_no_towers_suggests_the_option(tmp_path, capsys):
    p = write_city(tmp_path / "nomast.osm", mast=False)
    rc, _, err = run(["maps", "--city", str(p), "--quiet", "--cache-dir", str(tmp_path / "c")], capsys)
    assert rc == 3 and "--towers" in err


def test_no_subcommand_prints_help(capsys):
    assert main([]) == 2
    assert "maps" in capsys.readouterr().err


def test_parser_structure():
    parser = build_parser()
    args = parser.parse_args(["maps", "--city", "helsinki"])
    assert args.top is None and args.resolution is None and callable(args.run)  # the settings' values
    assert resolved_settings(args, top=args.top, resolution=args.resolution) == DEFAULT
    assert parse_resolution("5") == (5.0, 5.0, 5.0)


def test_set_changes_any_setting_and_an_own_option_wins():
    parser = build_parser()
    args = parser.parse_args(["plan", "--city", "helsinki", "--set", "top=200", "--set", "niching=false",
                              "--set", "evaluations=900", "--evaluations", "700"])
    s = resolved_settings(args, top=args.top, resolution=args.resolution, evaluations=args.evaluations)
    assert (s.top, s.niching, s.evaluations) == (200.0, False, 700)
    for bad, match in ((["--set", "top=-5"], "positive"), (["--set", "nichng=0"], "did you mean niching"),
                       (["--top", "0"], "positive")):
        args = parser.parse_args(["maps", "--city", "helsinki", *bad])
        with pytest.raises(InputError, match=match):
            resolved_settings(args, top=args.top, resolution=args.resolution)


def test_console_script_exit_code(tmp_path):
    """The installed entry point reports errors as exit codes too."""
    proc = subprocess.run([sys.executable, "-m", "missionplanner.cli", "maps", "--city",
                           str(tmp_path / "missing.pbf"), "--quiet"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "no such file" in proc.stderr


@pytest.mark.parametrize("script", ["missionplanner", "ground-station"])
def test_the_installed_scripts_exit_with_the_commands_code_and_their_whole_output(tmp_path, script):
    # the scripts run `main` through `console_exit`, which skips the final garbage collection: the
    # exit code and every byte of the JSON object must still come out
    exe = Path(sys.executable).parent / script
    if not exe.is_file():
        pytest.skip(f"{script} is not installed beside {sys.executable} (pip install -e .)")
    if script == "missionplanner":
        from missionplanner.samples import block_osm

        good = ["maps", "--city", str(block_osm(tmp_path)), "--cache-dir", str(tmp_path / "cache"), "--json",
                "--quiet"]
        bad = ["maps", "--city", str(tmp_path / "missing.pbf"), "--json", "--quiet"]
    else:
        good = ["--version"]
        bad = ["upload", str(tmp_path / "missing.plan"), "--json", "--quiet"]
    done = subprocess.run([str(exe), *good], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["ok"] is True if script == "missionplanner" else done.stdout.startswith(script)
    failed = subprocess.run([str(exe), *bad], capture_output=True, text=True, timeout=300)
    assert failed.returncode == 2, failed.stderr
    assert json.loads(failed.stdout)["ok"] is False


@pytest.mark.slow
def test_embedded_helsinki_end_to_end(tmp_path, capsys):
    png = tmp_path / "hel.png"
    rc, out, err = run(["maps", "--city", "helsinki", "--cache-dir", str(tmp_path / "c"), "--plot", str(png)],
                       capsys)
    assert rc == 0, err
    assert "helsinki" in out and png.exists()
    assert "maps" in err                                      # the progress bar went to stderr
