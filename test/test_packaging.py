"""Packaging of the three ament_python packages, as installed rather than as edited in place.

A non-editable pip install into a temporary prefix must lay out the ament index, package.xml,
config/ and launch/ under share/ (the data_files an editable install skips), so that
`get_package_share_directory` finds them; a colcon build into a temporary folder must put every
console script at install/<pkg>/lib/<pkg>/<exe>, where `ros2 run` looks, and each must answer
--help from the installed code. package.xml and the launch files are checked statically (no
ros2cli or launch here). Sources are copied first, so no build/ or egg-info lands in the repo.
"""
import ast
import os
import shutil
import subprocess
import sys
import sysconfig
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / "package.xml").is_file())
BIN = Path(sys.executable).parent
ROS_MODULES = {"rclpy", "launch", "launch_ros", "ament_index_python"}  # imports that are ROS packages


def console_scripts(package: str) -> list[str]:
    """Executable names of setup.py's entry_points["console_scripts"], read from its source."""
    tree = ast.parse((SRC / package / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    return [ast.literal_eval(item).split("=")[0].strip() for item in value.elts]
    raise AssertionError(f"{package}/setup.py declares no console_scripts")


EXECUTABLES = [(package, exe) for package in PACKAGES for exe in console_scripts(package)]


def copy_sources(dest: Path) -> list[Path]:
    ignore = shutil.ignore_patterns("build", "*.egg-info", "__pycache__")
    return [Path(shutil.copytree(SRC / package, dest / package, ignore=ignore)) for package in PACKAGES]


def site_packages(prefix: Path) -> str:
    return sysconfig.get_path("purelib", vars={"base": str(prefix), "platbase": str(prefix)})


def assert_installed(prefix: Path, package: str) -> None:
    """The package's modules under prefix's site-packages, its index marker and share/ files."""
    modules = sorted(str(p.relative_to(SRC / package)) for p in (SRC / package / package).rglob("*.py"))
    site = Path(site_packages(prefix))
    assert sorted(str(p.relative_to(site)) for p in (site / package).rglob("*.py")) == modules
    share = prefix / "share" / package
    assert (prefix / "share/ament_index/resource_index/packages" / package).is_file(), package
    assert (share / "package.xml").read_bytes() == (SRC / package / "package.xml").read_bytes()
    for folder in ("config", "launch"):
        sources = sorted(p.name for p in (SRC / package / folder).iterdir() if p.is_file())
        assert sources, f"{package}/{folder}/ is empty"
        installed = sorted(p.name for p in (share / folder).glob("*"))
        assert installed == sources, f"{package}: share/{package}/{folder}/ has {installed}, not {sources}"


def locate(env: dict) -> list[str]:
    """Each package's share directory (ament index) and module file, as seen with `env`."""
    code = ("import importlib, sys\n"
            "from ament_index_python.packages import get_package_share_directory as share\n"
            "for p in sys.argv[1:]: print(share(p), importlib.import_module(p).__file__)")
    result = subprocess.run([sys.executable, "-c", code, *PACKAGES], env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return result.stdout.split()


@pytest.fixture(scope="module")
def pip_prefix(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("pip")
    prefix = base / "prefix"
    # --ignore-installed: otherwise pip uninstalls the venv's editable installs of the same names.
    command = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
               "--no-compile", "--ignore-installed", "--prefix", str(prefix)]
    command += [str(path) for path in copy_sources(base)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    return prefix


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("colcon")
    copy_sources(base / "src")
    colcon = BIN / "colcon"
    assert colcon.is_file(), "colcon is not installed in the venv (requirements.txt)"
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}
    command = [str(colcon), "--log-base", "log", "build", "--base-paths", "src",
               "--build-base", "build", "--install-base", "install"]
    result = subprocess.run(command, cwd=base, env=env, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, (result.stdout + result.stderr)[-4000:]
    return base / "install"


def colcon_env(install: Path) -> dict:
    """What sourcing install/setup.bash sets for these packages."""
    return {**os.environ, "AMENT_PREFIX_PATH": os.pathsep.join(str(install / p) for p in PACKAGES),
            "PYTHONPATH": os.pathsep.join(site_packages(install / p) for p in PACKAGES)}


def test_pip_install_lays_out_ament_index_and_share(pip_prefix):
    for package in PACKAGES:
        assert_installed(pip_prefix, package)
    env = {**os.environ, "AMENT_PREFIX_PATH": str(pip_prefix), "PYTHONPATH": site_packages(pip_prefix)}
    found = locate(env)
    for package, share, module in zip(PACKAGES, found[0::2], found[1::2]):
        assert Path(share) == pip_prefix / "share" / package
        assert Path(module).is_relative_to(site_packages(pip_prefix)), module
    # the venv's own (editable) installs are untouched
    assert subprocess.run([sys.executable, "-c", "import " + ", ".join(PACKAGES)]).returncode == 0


def test_colcon_build_installs_ament_layout(colcon_install):
    for package in PACKAGES:
        assert_installed(colcon_install / package, package)
    found = locate(colcon_env(colcon_install))
    for package, share, module in zip(PACKAGES, found[0::2], found[1::2]):
        assert Path(share) == colcon_install / package / "share" / package
        assert Path(module).is_relative_to(colcon_install / package), module


@pytest.mark.parametrize("package,exe", EXECUTABLES, ids=[f"{p}.{e}" for p, e in EXECUTABLES])
def test_ros2_run_path_answers_help(colcon_install, package, exe):
    path = colcon_install / package / "lib" / package / exe
    assert os.access(path, os.X_OK), f"{path} missing (setup.cfg install_scripts?)"
    result = subprocess.run([str(path), "--help"], env=colcon_env(colcon_install),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "usage" in result.stdout.lower(), result.stdout


def imported_modules(files) -> set[str]:
    names = set()
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml(package):
    root = ET.parse(SRC / package / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == package
    assert root.findtext("export/build_type") == "ament_python"
    assert (SRC / package / "resource" / package).is_file()
    depends = {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag)}
    assert {d for d in depends if d.startswith("wsn_") or d in PACKAGES} <= set(PACKAGES)
    code = [p for p in (SRC / package).rglob("*.py") if "build" not in p.relative_to(SRC).parts
            and p.name != "setup.py"]
    ros = {m for m in imported_modules(code) - {package}
           if m in PACKAGES or m in ROS_MODULES or m.endswith(("_msgs", "_interfaces"))}
    assert ros <= depends, f"{package}/package.xml lacks <exec_depend> on {sorted(ros - depends)}"


LAUNCH_FILES = sorted(SRC.glob("*/launch/*.py"))


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=[f"{p.parts[-3]}/{p.name}" for p in LAUNCH_FILES])
def test_launch_file_names_real_executables_and_configs(path):
    tree = ast.parse(path.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]

    def literal(node):
        assert isinstance(node, ast.Constant), f"{path.name}:{node.lineno}: not a literal string"
        return node.value

    def called(name):
        return [c for c in calls if name in (getattr(c.func, "id", None), getattr(c.func, "attr", None))]

    nodes = [{k.arg: literal(k.value) for k in c.keywords if k.arg in ("package", "executable")}
             for c in called("Node")]
    assert nodes, f"{path} starts no Node"
    for node in nodes:
        assert node["package"] in PACKAGES, node
        assert node["executable"] in console_scripts(node["package"]), node
    shares = {literal(c.args[0]) for c in called("get_package_share_directory")}
    assert shares <= set(PACKAGES), shares
    yamls = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
             and isinstance(n.value, str) and n.value.endswith(".yaml")}
    for yaml_name in yamls:
        assert any((SRC / p / "config" / yaml_name).is_file() for p in shares), \
            f"{path.name}: {yaml_name} is in no config/ of {sorted(shares)}"
