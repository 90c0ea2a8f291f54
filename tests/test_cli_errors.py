"""Bad invocations of every subcommand: exit code 2, one stderr line naming the flag, nothing written.

Each case runs in-process through ``halfcar_gym.cli.main``; a few run as real processes.  The
expected range in a message comes from the constant the code uses (the environments' speed
limits, the damper's integrable amplitude), not from numbers written again here.
"""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from halfcar_gym.analysis.damper_rig import damper_force, hysteresis_loops, max_amplitude
from halfcar_gym.cli import main
from halfcar_gym.physics.params import SPEED_LIMITS

SPEED_RANGE = f"[{SPEED_LIMITS[0]:g}, {SPEED_LIMITS[1]:g}] m/s"

# (argv, text the single error line must hold); "OUT" is replaced by a fresh output folder,
# "FILE" by the path of an existing file.
BAD = [
    (["damper", "--amplitude", "2", "--out", "OUT"], f"--amplitude must lie in (0, {max_amplitude():g}] m"),
    (["damper", "--amplitude", "3", "--out", "OUT"], "--amplitude"),
    (["damper", "--amplitude", "5", "--out", "OUT"], "--amplitude"),
    (["damper", "--amplitude", "10", "--json", "--out", "OUT"], "--amplitude"),
    (["damper", "--amplitude", "0", "--out", "OUT"], "--amplitude"),
    (["damper", "--currents", "3", "--out", "OUT"], "--currents must lie in [0, 1.5] A"),
    (["damper", "--frequency", "0", "--out", "OUT"], "--frequency"),
    (["damper", "--cycles", "0", "--out", "OUT"], "--cycles"),
    (["damper", "--out", "FILE"], "--out"),
    (["damper", "--out", "FILE/sub"], "--out"),
    (["simulate", "--realizations", "1"], "--realizations must be an integer >= 2"),
    (["simulate", "--realizations", "1e9"], "--realizations must be at most"),
    (["simulate", "--realizations", "many"], "--realizations"),
    (["simulate", "--speed", "1000"], f"--speed must lie in {SPEED_RANGE}"),
    (["simulate", "--speed", "0.5"], "--speed"),
    (["simulate", "--seed", "-1"], "--seed must be an integer >= 0"),
    (["simulate", "--duration", "nan"], "--duration"),
    (["simulate", "--transient", "-1"], "--transient"),
    (["simulate", "--current-rear", "1.6"], "--current-rear must lie in [0, 1.5] A"),
    (["simulate", "--no-such-flag"], "--no-such-flag"),
    (["analyze", "--speed", "1000"], f"--speeds must lie in {SPEED_RANGE}"),
    (["analyze", "--speed", "10", "--speed", "10"], "--speeds must be distinct"),
    (["analyze", "--speeds", "10,,20"], "--speeds/--speed: empty item in '10,,20'"),
    (["analyze", "--speeds", "10,"], "--speeds/--speed: empty item"),
    (["analyze", "--current-front", "-0.1", "--speed", "10"], "--current-front must lie in [0, 1.5] A"),
    (["analyze", "--current-rear", "1.6"], "--current-rear must lie in [0, 1.5] A"),
    (["verify", "--realizations", "1", "--out", "OUT"], "--realizations must be an integer >= 2"),
    (["verify", "--speeds", "5,5.0000001", "--out", "OUT"], "--speeds must be distinct"),
    (["verify", "--speeds", "60", "--out", "OUT"], f"--speeds must lie in {SPEED_RANGE}"),
    (["verify", "--seed", "-1", "--out", "OUT"], "--seed"),
    (["verify", "--out", "FILE"], "--out"),
    (["benchmark", "--speeds", "10,10", "--out", "OUT"], "--speeds must be distinct"),
    (["benchmark", "--speeds", "10,10.0000001", "--out", "OUT"], "--speeds must be distinct"),
    (["benchmark", "--speeds", "", "--out", "OUT"], "--speeds"),
    (["benchmark", "--speeds", "0.5,10", "--out", "OUT"], f"--speeds must lie in {SPEED_RANGE}"),
    (["benchmark", "--policies", "", "--out", "OUT"], "--policies"),
    (["benchmark", "--policies", ",", "--out", "OUT"], "--policies"),
    (["benchmark", "--policies", "soft,,hard", "--out", "OUT"], "--policies: empty item"),
    (["benchmark", "--speeds", "10,,20", "--out", "OUT"], "--speeds: empty item"),
    (["benchmark", "--speeds", "10,x", "--out", "OUT"], "--speeds: '10,x' must be comma-separated numbers"),
    (["benchmark", "--policies", "hinf-active", "--scenario", "pothole", "--speeds", "5", "--duration", "1",
      "--out", "OUT"], "scenario 'pothole'"),
    (["bound", "--start-from", "hinf-active", "--out", "OUT"], "--start-from: 'hinf-active' runs on"),
    (["bound", "--start-from", "nope", "--out", "OUT"], "--start-from: policy must be one of"),
    (["bound", "--speeds", "10,10", "--out", "OUT"], "--speeds must be distinct"),
    (["benchmark", "--policies", "soft,soft", "--out", "OUT"], "--policies"),
    (["benchmark", "--policies", "soft,nope", "--out", "OUT"], "--policies"),
    (["benchmark", "--workers", "0", "--out", "OUT"], "--workers must be an integer >= 1"),
    (["benchmark", "--workers", "-2", "--out", "OUT"], "--workers"),
    (["benchmark", "--realizations", "1", "--out", "OUT"], "--realizations"),
    (["benchmark", "--realizations", "1e9", "--out", "OUT"], "--realizations"),
    (["benchmark", "--seed", "-1", "--out", "OUT"], "--seed"),
    (["benchmark", "--policies", "soft", "--paired", "hard", "--out", "OUT"], "--paired"),
    (["benchmark", "--policies", "soft", "--out", "FILE"], "--out"),
    (["reproduce", "--out", "FILE"], "--out"),
    (["reproduce", "--seed", "-1", "--out", "OUT"], "--seed"),
    (["weights", "--population", "3", "--out", "OUT"], "--population"),
    (["weights", "--generations", "0", "--out", "OUT"], "--generations"),
    (["weights", "--speeds", "10,10", "--out", "OUT"], "--speeds"),
    (["weights", "--preview-distance", "-1", "--out", "OUT"], "--preview-distance"),
    (["weights", "--out", "FILE"], "--out"),
    (["train", "--seed", "-1", "--out", "OUT"], "--seed"),
    (["imitate", "--teacher", "no-such-policy", "--out", "OUT"], "--teacher must be a registry policy"),
    (["imitate", "--teacher", "skyhook-continuous", "--out", "OUT"], "force demand"),
    (["imitate", "--roads", "0", "--out", "OUT"], "--roads must be an integer >= 1"),
    (["imitate", "--speeds", "1000", "--out", "OUT"], f"--speeds must lie in {SPEED_RANGE}"),
    (["imitate", "--speeds", "10,10", "--out", "OUT"], "--speeds"),
    (["imitate", "--duration", "0", "--out", "OUT"], "--duration"),
    (["imitate", "--history", "0", "--out", "OUT"], "--history must be an integer in [1, 50]"),
    (["train", "--timesteps", "0", "--out", "OUT"], "--timesteps"),
    (["train", "--preview-distance", "-1", "--out", "OUT"], "--preview-distance"),
    (["train", "--preview-distance", "60", "--out", "OUT"], "--preview-distance"),
    (["train", "--out", "FILE"], "--out"),
    (["export", "no-such-policy", "--onnx", "OUT/p.onnx"], "POLICY: no trained policy 'no-such-policy'"),
    (["export", "es-preview-memory", "--onnx", "OUT/p.onnx"], "cannot be exported to ONNX"),
    (["damper", "--dpi", "5", "--out", "OUT"], "--dpi must be an integer in [20, 1200], got 5"),
    (["benchmark", "--dpi", "5000", "--out", "OUT"], "--dpi must be an integer in [20, 1200]"),
    (["curves", "no-such-policy", "--out", "OUT"], "policies: no trained policy 'no-such-policy'"),
    (["curves", "learned-fast", "--workers", "0", "--out", "OUT"], "--workers must be an integer >= 1"),
    (["curves", "learned-fast", "--out", "FILE"], "--out"),
]


def _code(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:         # argparse's own errors
        return exc.code


def _files(folder) -> list:
    return [os.path.join(d, f) for d, _, fs in os.walk(folder) for f in fs]


@pytest.mark.parametrize("argv, expected", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_invocation_is_one_line_naming_the_flag(argv, expected, tmp_path, capsys):
    out, file = tmp_path / "out", tmp_path / "file"
    file.write_text("not a folder")
    argv = [a.replace("OUT", str(out)).replace("FILE", str(file)) for a in argv]
    assert _code(argv) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith(f"halfcar-gym {argv[0]}: error: ") and expected in lines[0], lines[0]
    assert cap.out == ""
    assert not out.exists() and file.read_text() == "not a folder"        # checked before any folder is made


@pytest.mark.parametrize("argv", [["benchmark", "--policies", "soft,sac-preview"],
                                  ["bound", "--start-from", "sac-preview", "--speeds", "10"]])
def test_a_policy_without_its_extra_is_refused_before_any_work(argv, tmp_path, capsys, monkeypatch):
    """As without the [rl] extra (its modules reported missing): one line, exit 2, no bar, no folder."""
    from halfcar_gym import registry

    spec = registry.spec("sac-preview")
    monkeypatch.setattr(type(spec), "missing", lambda self: ("torch",) if self is spec else ())
    out = tmp_path / "X"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'sac-preview' needs the [rl] extra (torch not installed)" in err, err
    assert not out.exists()


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes to read-only folders")
def test_read_only_output_folder_is_refused_before_computing(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["verify", "--out", str(ro)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--out" in err[0] and "writable" in err[0]
    finally:
        ro.chmod(0o700)


def _cli(*argv, timeout=120):
    return subprocess.run([sys.executable, "-m", "halfcar_gym.cli", *argv], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("argv, flag", [
    (["damper", "--amplitude", "2", "--json"], "--amplitude"),
    (["benchmark", "--speeds", "10,10", "--json"], "--speeds"),
    (["simulate", "--realizations", "many"], "--realizations"),
    (["simulate", "--realizations", "1000000000"], "--realizations"),
])
def test_a_real_process_exits_2_with_one_line(argv, flag, tmp_path):
    res = _cli(*argv, "--out", str(tmp_path / "out")) if argv[0] != "simulate" else _cli(*argv)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and flag in lines[0] and res.stdout == ""
    assert not (tmp_path / "out").exists() or _files(tmp_path / "out") == []


def test_unreachable_scheduler_is_one_line_naming_the_flag(tmp_path):
    pytest.importorskip("distributed")
    import socket

    with socket.socket() as s:                   # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    res = _cli("benchmark", "--policies", "soft", "--speeds", "10", "--realizations", "2", "--duration", "0.1",
               "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "out"))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--scheduler" in lines[0] and "within 5 s" in lines[0], res.stderr
    assert _files(tmp_path / "out") == []


def test_json_of_a_valid_damper_run_is_strict_json(tmp_path, capsys):
    """An amplitude just below the limit integrates to finite forces, and --json is strict JSON."""
    amp = f"{math.floor(max_amplitude() * 1e4) / 1e4}"
    assert main(["damper", "--amplitude", amp, "--cycles", "1", "--currents", "1.5", "--out", str(tmp_path),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert all(f > 0 for f in out["peak_force"])


def test_the_amplitude_limit_is_where_the_test_step_stops_converging():
    """Below the limit the test's 2000 steps per cycle give the second cycle's forces of 8000 steps
    per cycle (a second, finer integration); at twice the limit the 2000-step integration, run directly, does
    not give the 16000-step forces (it gives NaN).  The limit does not depend on the frequency."""
    lim = max_amplitude()
    for freq in (1.67, 10.0):
        coarse = hysteresis_loops(amplitude=0.99 * lim, frequency=freq, currents=[0.0, 1.5], cycles=2)
        fine = hysteresis_loops(amplitude=0.99 * lim, frequency=freq, currents=[0.0, 1.5], cycles=2,
                                steps_per_cycle=8000)
        last = slice(coarse.steps_per_cycle, None)          # the second cycle, past the start-up
        assert np.allclose(coarse.force[:, last], fine.force[:, 4 * coarse.steps_per_cycle::4], rtol=0,
                           atol=1e-3 * fine.peak_force.max())
        phase = 2 * np.pi * np.arange(2 * 2000 + 1) / 2000
        x, v = 2 * lim * np.sin(phase), 2 * lim * 2 * np.pi * freq * np.cos(phase)
        over = damper_force(x, 1 / (2000 * freq), 1.5, velocity=v)
        true = hysteresis_loops(amplitude=2 * lim, frequency=freq, currents=[1.5], cycles=2, steps_per_cycle=16000)
        assert 2 * lim < max_amplitude(16000)
        assert not (np.isfinite(over).all() and abs(np.abs(over).max() / true.peak_force[0] - 1) < 0.01)
    with pytest.raises(ValueError, match="amplitude"):
        hysteresis_loops(amplitude=1.01 * lim)


def test_list_flags_have_one_syntax_comma_or_repeated():
    """Every list flag reads ``a,b`` and ``--flag a --flag b`` alike; a given list replaces the
    default instead of extending it."""
    from halfcar_gym.cli import build_parser

    parse = build_parser().parse_args
    for cmd, flag, dest in (("verify", "--speeds", "speeds"), ("verify", "--currents", "currents"),
                            ("benchmark", "--speeds", "speeds"), ("bound", "--speeds", "speeds"),
                            ("damper", "--currents", "currents"), ("analyze", "--speeds", "speeds"),
                            ("weights", "--speeds", "speeds")):
        comma = getattr(parse([cmd, flag, "1,1.5"]), dest)
        repeated = getattr(parse([cmd, flag, "1", flag, "1.5"]), dest)
        assert comma == repeated == [1.0, 1.5], (cmd, flag)
    names = parse(["benchmark", "--policies", "soft,hard", "--policies", "skyhook"]).policies
    assert names == ["soft", "hard", "skyhook"]
    assert parse(["analyze"]).speeds == [parse(["simulate"]).speed]          # one default speed


def test_version_and_module_entry_point():
    import subprocess
    import sys

    from halfcar_gym import __version__

    out = subprocess.run([sys.executable, "-m", "halfcar_gym", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == f"halfcar-gym {__version__}"


def test_without_the_rl_extra_the_benchmark_keeps_what_needs_no_torch(monkeypatch, capsys):
    import importlib.util

    from halfcar_gym import registry
    from halfcar_gym.cli.benchmark import default_policies

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in ("torch", "stable_baselines3") else real(name, *a))
    names = default_policies(quiet=False)
    err = capsys.readouterr().err
    learned = {n: s for n, s in registry.specs().items() if s.source == "halfcar_gym.agents"}
    laws = [n for n, s in learned.items() if not s.requires]
    nets = [n for n, s in learned.items() if s.requires]
    assert laws and nets, "the shipped set should hold both searched laws and networks"
    assert set(laws) <= set(names) and not set(nets) & set(names)
    assert "left out" in err and all(n in err for n in nets) and "[rl]" in err


def test_train_without_the_rl_extra_is_one_line(tmp_path):
    import subprocess
    import sys

    code = ("import sys, importlib.abc\n"
            "class Block(importlib.abc.MetaPathFinder):\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('torch', 'stable_baselines3'):\n"
            "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
            "sys.meta_path.insert(0, Block())\n"
            "from halfcar_gym.cli import main\n"
            f"sys.exit(main(['train', '--config', 'sac-preview', '--timesteps', '10', '--out', {str(tmp_path)!r}]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "[rl]" in lines[0] and "Traceback" not in out.stderr


def test_registry_make_without_the_extra_raises_one_error_naming_it(monkeypatch):
    """As without the [rl] extra: registry.make raises MissingExtraError (an ImportError) with the
    CLI's message, before building anything, and registry.not_installed names the policy."""
    from halfcar_gym import registry

    spec = registry.spec("sac-preview")
    monkeypatch.setattr(type(spec), "missing", lambda self: ("torch",) if self is spec else ())
    with pytest.raises(registry.MissingExtraError, match=r"'sac-preview' needs the \[rl\] extra \(torch not "
                                                         r'installed\): pip install "halfcar-gym\[rl\]"'):
        registry.make("sac-preview", env=object())          # refused before the env is looked at
    assert registry.not_installed() == {"sac-preview": "rl"}
    assert "sac-preview" in registry.names()
