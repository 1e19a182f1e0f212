"""The README's promises: its set-up commands, CI running the same test command, its tour,
every command of its command-line section, and `--small` for every example it lists."""

import importlib.util
import json
import pathlib
import re
import shlex

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _commands():
    block = re.search(r"```bash\n(.*?)```", README, re.S).group(1)
    return [line.split("#")[0].strip() for line in block.strip().splitlines()]


def test_readme_opens_with_two_commands_and_ci_runs_the_test_one():
    demo, tests = _commands()
    assert "jaxkin demo" in demo and "pip install -e ." in demo
    assert "pytest" in tests and ".[test]" in tests
    ci = (ROOT / ".ci" / "run").read_text()
    install, run = (part.strip() for part in tests.split("&&"))
    assert install.replace("pip", "python3 -m pip", 1).replace("-e", "-q -e", 1) in ci
    assert run.replace("python", "python3", 1) in ci


def test_tour_runs():
    code = re.search(r"```python\n(.*?)```", README, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["Ts"].shape[-2:] == (4, 4)
    assert namespace["J"].shape == (4096, 6, namespace["robot"].num_joints)


# ---- the command-line block: every command runs, at a tiny size ---------------------------

# Appended to the README's own arguments (argparse keeps the last value): same code paths,
# seconds instead of minutes.
_TINY = {
    "workspace": ["--samples", "1500", "--voxel-size", "0.4"],
    "demo": ["--samples", "256", "--ik-samples", "0"],  # its IK: test_cli's bench
    "bench": ["--batch", "256", "--ik-batch", "0", "--repeats", "1"],  # demo's batch: shared FK
}


def _cli_block() -> list[list[str]]:
    blocks = re.findall(r"```bash\n(.*?)```", README, re.S)
    block = next(b for b in blocks if "jaxkin info" in b)
    return [shlex.split(line.split("#")[0]) for line in block.strip().splitlines()]


def test_every_cli_command_of_the_readme_runs(tmp_path, monkeypatch, capsys):
    """In this process, one after another: programs the commands share compile once."""
    from jaxkin import cli

    commands = _cli_block()
    assert {c[1] for c in commands} == {"info", "fk", "ik", "workspace", "demo", "bench"}
    monkeypatch.chdir(tmp_path)  # the commands' output files land here
    monkeypatch.setenv("JAXKIN_NO_CACHE", "1")  # leave this process's JAX config alone
    results = {}
    for argv in commands:
        assert argv[0] == "jaxkin"
        rc = cli.main([*argv[1:], *_TINY.get(argv[1], []), "--json"])
        out, err = capsys.readouterr()
        assert rc == 0, (argv, err)
        results[" ".join(argv)] = json.loads(out)
    assert all(r.get("robot") for r in results.values())
    for name in ("map.npz", "map.png", "bench.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    (ik,) = (r for k, r in results.items() if k.startswith("jaxkin ik"))
    assert ik["success"] and ik["position_error"] < 1e-5
    (info,) = (r for k, r in results.items() if k == "jaxkin info ur5")
    assert info["num_joints"] == 6  # UR5: six revolute joints (MR Example 4.5)...
    assert info["num_tree_joints"] == 7  # ...and the fixed joint of its "ee" frame
    (demo,) = (r for k, r in results.items() if k.startswith("jaxkin demo"))
    assert demo["samples"] == 256 and demo["reach_m"]["max"] > 0
    # The figure script named in the same section reads what `bench --out` wrote.
    pytest.importorskip("matplotlib")
    spec = importlib.util.spec_from_file_location("plot_bench", ROOT / "benchmarks" /
                                                  "plot_bench.py")
    plot_bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plot_bench)
    assert plot_bench.main(["bench.json", "bench.png"]) == 0
    assert (tmp_path / "bench.png").read_bytes()[:4] == b"\x89PNG"


def test_every_example_in_the_readme_accepts_small(capsys):
    names = re.findall(r"\| `examples/(\w+)\.py` \|", README)
    assert sorted(names) == sorted(p.stem for p in (ROOT / "examples").glob("*.py"))
    for name in names:
        spec = importlib.util.spec_from_file_location(f"readme_{name}", ROOT / "examples" /
                                                      f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        with pytest.raises(SystemExit) as e:
            module.main(["--small", "--help"])
        assert e.value.code == 0 and "--small" in capsys.readouterr().out, name
