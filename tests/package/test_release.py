"""The release set-up: the README's wheel command (scripts/build-wheel), .ci/run, and the hosted
release workflow (.github/workflows/release.yml) agree on platforms, tags and maturin options."""

from __future__ import annotations

import re
import shlex
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
SCRIPT = ROOT / "scripts" / "build-wheel"
CI_RUN = ROOT / ".ci" / "run"
WORKFLOW = ROOT / ".github" / "workflows" / "release.yml"

# Every platform the release builds: Rust target -> the runner's OS family.
PLATFORMS = {
    "x86_64-unknown-linux-gnu": "ubuntu",
    "aarch64-unknown-linux-gnu": "ubuntu",
    "x86_64-apple-darwin": "macos",
    "aarch64-apple-darwin": "macos",
    "x86_64-pc-windows-msvc": "windows",
}
# Options of the local build that stand in for the manylinux2014 container of the hosted build.
LOCAL_ONLY = ["--zig", "--compatibility", "manylinux2014"]


def _version() -> str:
    m = re.search(r'^version = "([^"]+)"$', (ROOT / "pyproject.toml").read_text(), flags=re.M)
    assert m
    return m.group(1)


def _wheel_name() -> str:
    return f"phaserkit-{_version()}-cp310-abi3-manylinux2014_x86_64.manylinux_2_17_x86_64.whl"


def _sh_blocks(text: str) -> list[str]:
    return [b.strip() for b in re.findall(r"```sh\n(.*?)```", text, flags=re.S)]


def _readme_wheel_command() -> str:
    cmds = [b for b in _sh_blocks(README.read_text()) if "build-wheel" in b]
    assert len(cmds) == 1, f"the README should show one wheel command, found {cmds}"
    return cmds[0]


def _maturin_build_options() -> list[str]:
    """The options of the script's one `maturin build` line."""
    lines = [ln for ln in SCRIPT.read_text().splitlines() if ln.strip().startswith("maturin build")]
    assert len(lines) == 1, lines
    return shlex.split(lines[0])[2:]


def _workflow() -> dict[str, Any]:
    wf = yaml.safe_load(WORKFLOW.read_text())
    assert isinstance(wf, dict)
    return wf


def _maturin_steps(job: dict[str, Any]) -> list[dict[str, Any]]:
    return [s for s in job["steps"] if str(s.get("uses", "")).startswith("PyO3/maturin-action@")]


def _wheel_jobs(wf: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {
        name: job
        for name, job in wf["jobs"].items()
        if any(s.get("with", {}).get("command", "build") == "build" for s in _maturin_steps(job))
    }


def _matrix_entries(job: dict[str, Any]) -> list[dict[str, Any]]:
    entries = job.get("strategy", {}).get("matrix", {}).get("include", [])
    assert entries, "the wheel job lists its platforms as matrix include entries"
    return entries


def _uploads_dist(job: dict[str, Any], suffix: str) -> bool:
    return any(
        str(s.get("uses", "")).startswith("actions/upload-artifact@")
        and str(s["with"]["path"]).startswith("dist/")
        and str(s["with"]["path"]).endswith(suffix)
        for s in job["steps"]
    )


# --- the README's wheel command and the script it runs ---


def test_readme_wheel_command_is_the_script_and_ci_runs_it_verbatim():
    cmd = _readme_wheel_command()
    assert cmd == "scripts/build-wheel"
    assert SCRIPT.stat().st_mode & 0o111, "scripts/build-wheel must be executable"
    assert cmd in [ln.strip() for ln in CI_RUN.read_text().splitlines()], ".ci/run runs the README's wheel command"


def test_wheel_lands_in_an_emptied_dist_with_the_lab_pc_tags():
    opts = _maturin_build_options()
    assert opts[opts.index("--out") + 1] == "dist"
    assert opts[opts.index("--compatibility") + 1] == "manylinux2014"
    assert "--zig" in opts and "--release" in opts and "--locked" in opts
    lines = [ln.strip() for ln in SCRIPT.read_text().splitlines()]
    build = next(i for i, ln in enumerate(lines) if ln.startswith("maturin build"))
    assert "rm -rf dist" in lines[:build], "dist/ is emptied before the build"
    assert any(ln.startswith("python -m pip install") and "ziglang" in ln for ln in lines[:build])


def test_readme_names_the_wheel_and_the_lab_pc_install():
    text = README.read_text()
    name = _wheel_name()
    assert f"dist/{name}" in text, "the README says where the wheel lands"
    installs = [b for b in _sh_blocks(text) if f"pip install 'dist/{name}[plot]'" in b]
    assert installs, "the README shows the lab PC's install with the plot extra"
    # cp310-abi3 in the name is what pyo3's abi3 feature and requires-python give.
    assert re.search(r'^pyo3 = \{.*"abi3-py310"', (ROOT / "Cargo.toml").read_text(), flags=re.M)
    assert 'requires-python = ">=3.10"' in (ROOT / "pyproject.toml").read_text()


def test_readme_says_which_platforms_are_built_where():
    text = README.read_text()
    assert ".github/workflows/release.yml" in text
    for words in ["Linux x86-64", "aarch64", "macOS x86-64 and arm64", "Windows x86-64", "sdist", "manylinux2014"]:
        assert words.replace(" ", "") in re.sub(r"\s+", "", text), words


# --- the release workflow ---


def test_workflow_runs_on_tags_and_by_hand():
    wf = _workflow()
    on = wf.get("on", wf.get(True))  # YAML 1.1 reads the key `on` as True
    assert on is not None
    assert on["push"]["tags"] == ["v*"]
    assert "workflow_dispatch" in on


def test_workflow_builds_every_platform():
    jobs = _wheel_jobs(_workflow())
    entries = [e for job in jobs.values() for e in _matrix_entries(job)]
    targets = [e["target"] for e in entries]
    assert sorted(targets) == sorted(PLATFORMS), "a platform was dropped or added: update PLATFORMS and the README"
    for e in entries:
        assert str(e["runner"]).startswith(PLATFORMS[e["target"]]), e
    for job in jobs.values():
        (step,) = _maturin_steps(job)
        assert step["with"]["target"] == "${{ matrix.target }}"
        assert job["runs-on"] == "${{ matrix.runner }}"
        assert _uploads_dist(job, ".whl")


def test_workflow_wheels_are_abi3_and_manylinux2014():
    wf = _workflow()
    for job in _wheel_jobs(wf).values():
        (step,) = _maturin_steps(job)
        assert str(step["with"]["manylinux"]) == "2014"
        python = [s for s in job["steps"] if str(s.get("uses", "")).startswith("actions/setup-python@")]
        assert python and str(python[0]["with"]["python-version"]) == "3.10"  # abi3's floor
    args = shlex.split(wf["env"]["MATURIN_ARGS"])
    # One abi3 wheel per platform: no per-interpreter builds.
    assert not {"-i", "--interpreter", "--find-interpreter"} & set(args)


def test_workflow_uses_the_local_builds_maturin_options():
    wf = _workflow()
    local = _maturin_build_options()
    for opt in LOCAL_ONLY:
        local.remove(opt)
    assert shlex.split(wf["env"]["MATURIN_ARGS"]) == local
    for job in _wheel_jobs(wf).values():
        (step,) = _maturin_steps(job)
        assert step["with"]["args"] == "${{ env.MATURIN_ARGS }}"


def test_workflow_builds_the_sdist():
    jobs = _workflow()["jobs"]
    sdist = [j for j in jobs.values() if any(s.get("with", {}).get("command") == "sdist" for s in _maturin_steps(j))]
    assert len(sdist) == 1
    assert _uploads_dist(sdist[0], ".tar.gz")


def test_workflow_publishes_only_tags_after_every_build():
    wf = _workflow()
    publish = wf["jobs"]["publish"]
    assert "refs/tags/" in publish["if"]
    assert set(publish["needs"]) == set(wf["jobs"]) - {"publish"}
    assert publish["permissions"] == {"id-token": "write"}  # trusted publishing, no token
    assert any(str(s.get("uses", "")).startswith("pypa/gh-action-pypi-publish@") for s in publish["steps"])


@pytest.mark.parametrize("target", sorted(PLATFORMS))
def test_dropping_a_platform_is_caught(target, monkeypatch):
    wf = _workflow()
    for job in _wheel_jobs(wf).values():
        job["strategy"]["matrix"]["include"] = [e for e in _matrix_entries(job) if e["target"] != target]
    monkeypatch.setattr(yaml, "safe_load", lambda _text: wf)
    with pytest.raises(AssertionError):
        test_workflow_builds_every_platform()
