# Release build on GitHub Actions: one abi3 wheel (CPython >= 3.10) per platform, plus the sdist.
#
#   Linux x86-64 and aarch64  manylinux2014 (glibc >= 2.17), in the manylinux2014 containers
#   macOS x86-64 and arm64    both on an arm64 runner (x86-64 cross-compiled)
#   Windows x86-64
#   sdist                     built, then installed from source as a check
#
# The Linux x86-64 wheel is also built locally by scripts/build-wheel (the README's command), which
# uses zig instead of the container for the same glibc 2.17 floor. Both use MATURIN_ARGS below;
# tests/test_release.py checks that they agree and that no platform is dropped.
#
# Runs on a version tag (v*) or by hand; the wheels and the sdist are kept as artifacts. On a tag
# they are also published to PyPI by trusted publishing (the `pypi` environment; no token stored).
name: release

on:
  push:
    tags: ["v*"]
  workflow_dispatch:

permissions:
  contents: read

env:
  # scripts/build-wheel's maturin options without the two that stand in for the manylinux container
  # (--zig --compatibility manylinux2014); on Linux the `manylinux: "2014"` input sets the tag.
  MATURIN_ARGS: --release --locked --out dist

jobs:
  wheels:
    name: wheel ${{ matrix.platform }}
    runs-on: ${{ matrix.runner }}
    strategy:
      fail-fast: false
      matrix:
        include:
          - platform: linux-x86_64
            runner: ubuntu-latest
            target: x86_64-unknown-linux-gnu
            smoke: true
          - platform: linux-aarch64
            runner: ubuntu-latest
            target: aarch64-unknown-linux-gnu
            smoke: false # cross-compiled; the runner cannot run it
          - platform: macos-x86_64
            runner: macos-14
            target: x86_64-apple-darwin
            smoke: false # cross-compiled on the arm64 runner
          - platform: macos-arm64
            runner: macos-14
            target: aarch64-apple-darwin
            smoke: true
          - platform: windows-x86_64
            runner: windows-latest
            target: x86_64-pc-windows-msvc
            smoke: true
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.10" # the oldest CPython the abi3 wheel serves
      - name: build the wheel
        uses: PyO3/maturin-action@v1
        with:
          command: build
          target: ${{ matrix.target }}
          manylinux: "2014" # ignored off Linux
          args: ${{ env.MATURIN_ARGS }}
      - name: install the wheel in a fresh venv and run it
        if: matrix.smoke
        shell: bash
        run: |
          python -m venv "$RUNNER_TEMP/lab"
          bin="$RUNNER_TEMP/lab/bin"; [ -d "$bin" ] || bin="$RUNNER_TEMP/lab/Scripts"
          "$bin/python" -m pip install dist/*.whl
          cd "$RUNNER_TEMP"
          "$bin/phaserkit" --version
          "$bin/phaserkit" demo --plant sma --no-progress
      - uses: actions/upload-artifact@v4
        with:
          name: wheel-${{ matrix.platform }}
          path: dist/*.whl
          if-no-files-found: error

  sdist:
    name: sdist
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.10"
      - name: build the sdist
        uses: PyO3/maturin-action@v1
        with:
          command: sdist
          args: --out dist
      - name: build and install from the sdist in a fresh venv
        run: |
          python -m venv "$RUNNER_TEMP/lab"
          "$RUNNER_TEMP/lab/bin/python" -m pip install dist/*.tar.gz
          cd "$RUNNER_TEMP" && "$RUNNER_TEMP/lab/bin/phaserkit" --version
      - uses: actions/upload-artifact@v4
        with:
          name: sdist
          path: dist/*.tar.gz
          if-no-files-found: error

  publish:
    name: publish to PyPI
    if: startsWith(github.ref, 'refs/tags/v')
    needs: [wheels, sdist]
    runs-on: ubuntu-latest
    environment: pypi
    permissions:
      id-token: write # trusted publishing
    steps:
      - uses: actions/download-artifact@v4
        with:
          path: dist
          merge-multiple: true
      - uses: pypa/gh-action-pypi-publish@release/v1
        with:
          packages-dir: dist
