"""The packages' public API: every exported name resolves, and the lazy table agrees with
the imports type checkers see."""

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _type_checking_imports(package: str) -> dict[str, str]:
    tree = ast.parse((ROOT / package / "__init__.py").read_text())
    names = {}
    for node in tree.body:
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom)
                names.update({a.name: imp.module for a in imp.names})
    return names


@pytest.mark.parametrize("package", ["sim", "study"])
def test_exports_resolve_and_match_type_checking_imports(package):
    module = importlib.import_module(package)
    exports = module._EXPORTS
    assert module.__all__ == sorted(exports)
    assert _type_checking_imports(package) == exports
    for name, source in exports.items():
        assert getattr(module, name) is getattr(importlib.import_module(source), name)
    assert sorted(dir(module)) == sorted(exports)
    # a name equal to a submodule's would be replaced by the module once that is imported
    submodules = {p.stem for p in (ROOT / package).iterdir()
                  if p.suffix == ".py" or (p / "__init__.py").exists()}
    assert not submodules & set(exports)


def test_unknown_name_is_an_attribute_error():
    import study

    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        study.nope  # noqa: B018


def test_import_study_is_cheap():
    """``import study`` must not pull in the heavy layers (the CLI's start-up time)."""
    code = ("import sys, study, sim; heavy = [m for m in ('scipy', 'pandas', 'mujoco') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_sim_never_imports_study():
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "sim").rglob("*.py")
                 if any(isinstance(n, ast.ImportFrom | ast.Import) and any(
                     (getattr(n, "module", None) or a.name).split(".")[0] == "study"
                     for a in n.names) for n in ast.walk(ast.parse(p.read_text())))]
    assert offenders == []


def test_no_module_over_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in [*(ROOT / "sim").rglob("*.py"),
                                                   *(ROOT / "study").rglob("*.py")]
            if (n := len(p.read_text().splitlines())) > 400}
    assert long == {}


def test_choices_match_the_registries():
    """study.choices holds the names the parsers offer; the machinery must agree."""
    from study import choices
    from study.bench import BENCHMARKS
    from study.identification.conventions import PRESETS

    assert tuple(BENCHMARKS) == choices.BENCHMARK_NAMES
    assert tuple(PRESETS) == choices.CONVENTION_PRESETS
    assert choices.DEFAULT_PRESET in PRESETS and choices.DEFAULT_OBJECTIVE in choices.OBJECTIVES


def test_the_command_line_parser_imports_no_machinery():
    """``python -m study --help`` stays fast: no scipy, pandas, MuJoCo or gymnasium."""
    code = ("import sys, study.cli\nstudy.cli.build_parser()\n"
            "heavy = [m for m in ('scipy', 'pandas', 'mujoco', 'gymnasium', 'study.calibration',"
            " 'study.experiments', 'study.env') if m in sys.modules]\nprint(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"
