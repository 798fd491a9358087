"""Every command quoted in README.md and docs/ names real things, and the quick ones run as
written: each executable's `--help`, a `simulate`, and an `evaluate` on a bundled bag.

A quoted command is a line of a ```bash block or an inline `code span` that starts with one of
the project's executables, `ros2`, `python` or `make`. Checked for each: the executable exists
(in its package, for `ros2 run`), every `--option` is in its `--help`, every repository path it
names exists, a `make` target is in the Makefile. Upper-case words (BAG, SITE.yaml) are
placeholders.
"""
from __future__ import annotations

import re
import shlex
import subprocess
import sys
from functools import lru_cache
from importlib.metadata import entry_points
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
PACKAGES = ("wsn_fusion_ros", "people_detector", "wsn_ranging_driver")
EXECUTABLES = {e.name: e.value.split(".")[0] for e in entry_points(group="console_scripts")
               if e.value.split(".")[0] in PACKAGES}
BIN = Path(sys.executable).parent
ROS_CLI = {"security", "topic", "bag", "param", "node", "doctor"}
REPO_DIRS = ("bags/", "src/", "test/", "bench/", "tools/", "docs/")


def quoted_commands(path: Path) -> list[str]:
    """The command lines quoted in one Markdown file."""
    text = path.read_text()
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        commands += [line.split(" #")[0].strip().rstrip("&").strip() for line in block.splitlines()
                     if line.strip() and not line.lstrip().startswith("#")]
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    first_words = tuple(EXECUTABLES) + ("ros2", "python", "make", "export")
    commands += [span.strip() for span in re.findall(r"`([^`\n]+)`", prose)
                 if span.split(" ")[0] in first_words and " " in span.strip()]
    return commands


ALL = sorted({(path.relative_to(ROOT).as_posix(), command)
              for path in DOCS for command in quoted_commands(path)})


@lru_cache(maxsize=None)
def help_text(executable: str) -> str:
    done = subprocess.run([str(BIN / executable), "--help"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, f"{executable} --help: {done.stderr}"
    return done.stdout


def makefile_targets() -> set[str]:
    return set(re.findall(r"^([a-z][a-z_-]*):", (ROOT / "Makefile").read_text(), re.M))


def placeholder(word: str) -> bool:
    """BAG, SITE.yaml, <executable>: a word the reader replaces."""
    return "<" in word or bool(re.search(r"[A-Z]{2,}", word))


def check(command: str) -> None:
    """Raise AssertionError naming what in `command` does not exist."""
    words = shlex.split(command)
    if words[0] == "export":
        assert all(re.fullmatch(r"[A-Z_]+=\S*", w) for w in words[1:]), command
        return
    if words[0] == "make":
        assert set(words[1:]) <= makefile_targets(), command
        return
    if words[0] == "python":
        target = words[2] if words[1] == "-m" and words[2] != "pytest" else None
        paths = words[3:] if words[1:3] == ["-m", "pytest"] else words[1:2]
        if target:
            assert subprocess.run([sys.executable, "-c", f"import {target}"]).returncode == 0
        for name in paths if words[1] != "-c" else ():
            assert (ROOT / name).exists(), f"{command}: no {name}"
        return
    if words[0] == "ros2":
        if words[1] in ROS_CLI:  # a full ROS install's command line tools
            return
        assert words[1] in ("run", "launch"), command
        package, executable = words[2], words[3]
        if placeholder(package) or placeholder(executable):
            return
        if words[1] == "launch":
            assert (ROOT / "src" / package / "launch" / executable).is_file(), command
            return
        assert EXECUTABLES.get(executable) == package, f"{command}: {package} has no {executable}"
        words = words[3:]
    assert words[0] in EXECUTABLES, command
    options = {w.split("=")[0] for w in words if w.startswith("--") and w != "--ros-args"}
    missing = [o for o in options
               if not re.search(rf"(?<![\w-]){re.escape(o)}(?![\w-])", help_text(words[0]))]
    assert not missing, f"{command}: {words[0]} has no {missing}"
    for word in words[1:]:
        if word.startswith(REPO_DIRS) and not placeholder(word):
            assert (ROOT / word.split(":=")[-1]).exists(), f"{command}: no {word}"


def test_the_docs_quote_commands():
    files = {path for path, _ in ALL}
    assert "README.md" in files and len(files) >= 6
    assert any(c.startswith("evaluate bags/") for _, c in ALL)


@pytest.mark.parametrize("path, command", ALL)
def test_quoted_command_names_real_things(path, command):
    check(command)


def test_the_check_catches_a_wrong_option_path_and_package():
    for wrong in ("evaluate bags/hallway_away --params bags/hallway_away.yaml",
                  "evaluate bags/no_such_bag --params-file bags/hallway_away.yaml",
                  "ros2 run people_detector fusion_node", "make no_such_target"):
        with pytest.raises(AssertionError):
            check(wrong)


@pytest.mark.parametrize("executable", sorted(EXECUTABLES))
def test_every_executable_answers_help(executable):
    assert "usage" in help_text(executable).lower()


def run_as_written(command: str, cwd: Path) -> None:
    words = shlex.split(command)
    done = subprocess.run([str(BIN / words[0]), *words[1:]], cwd=cwd, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, f"{command}: {done.stderr[-2000:]}"


def test_readme_simulate_and_evaluate_run_as_written(tmp_path):
    """In a folder where `bags` is the repository's, as on a fresh clone's root."""
    (tmp_path / "bags").symlink_to(ROOT / "bags")
    readme = [c for p, c in ALL if p == "README.md"]
    simulate = next(c for c in readme if c.startswith("simulate "))
    evaluate = next(c for c in readme if c.startswith("evaluate bags/"))
    run_as_written(simulate, tmp_path)
    output = shlex.split(simulate)[shlex.split(simulate).index("--output") + 1]
    assert (tmp_path / output / "metadata.yaml").is_file()
    run_as_written(evaluate, tmp_path)
    output = shlex.split(evaluate)[shlex.split(evaluate).index("--output-dir") + 1]
    assert (tmp_path / output / "metrics.json").is_file()
