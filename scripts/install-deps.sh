#!/usr/bin/env bash
# Installs every build and test dependency of cwp from Debian 12's packages.
# Idempotent and non-interactive; run as root (or through sudo).
set -euo pipefail

packages=(
  build-essential cmake pkg-config
  ccache                # compiler cache (used by the build when present)
  libtorch-dev          # PyTorch C++ API (CPU, 1.13): networks and autograd
  libgloo-dev           # Gloo's headers, for libtorch's c10d process groups (data-parallel training)
  libeigen3-dev         # linear algebra
  libdnnl-dev           # oneDNN: the image encoder's fused inference chain (the control step)
  libopenblas-pthread-dev  # OpenBLAS (libtorch's BLAS): the policy improvement's hand-written gradient
  libboost-math-dev     # Student's t distribution (Welch's test across seeds)
  libsdpa-dev           # SDPA semidefinite-program solver (static lib + MUMPS)
  libcli11-dev          # command-line parsing
  nlohmann-json3-dev    # JSON reports
  libgtest-dev libgmock-dev googletest
  libbenchmark-dev      # Google Benchmark
  libpng-dev            # PNG figures in reports
  libvisp-dev           # ViSP 3.5 (ships VISPConfig.cmake): image simulator, visual servoing
  libhdf5-dev           # flight datasets
  libssl-dev            # OpenSSL libcrypto: SHA-256 of every artefact, checked on load
  libcairo2-dev         # PNG figures (2D drawing, text)
  libavcodec-dev libavutil-dev  # H.264 video of the Tello link (decoder; libx264 encoder for the emulator)
  fonts-dejavu-core     # the font the figures use
  python3-jsonschema    # the test JsonOutputsMatchSchemas: JSON outputs against docs/schemas/
  python3-dev pybind11-dev  # the Python module cwp (python/)
  python3-numpy python3-pytest  # its arrays and its tests (ctest PythonTests)
  python3-torch         # PyTorch: the tests load exported policies (policy_torchscript.pt)
  python3-cvxopt        # the Lyapunov program's peer (bench/peers/lyapunov_peer.py) and its test
  python3-opencv        # INTER_AREA resize of the control step's peer (bench/peers/control_step_peer.py)
  chromium              # the report's browser test (headless, driven by playwright-core)
  clang                 # the fuzz build (fuzz/, scripts/fuzz.sh, the test FuzzSmoke): clang 14
  clang-format          # the format check of the CI (scripts/check-format.sh; .clang-format)
  universal-ctags       # the function-length check (scripts/check-function-length.py)
  libclang-rt-14-dev    # libFuzzer's runtime (libclang_rt.fuzzer-x86_64.a) and ASan/UBSan's
)

# Node.js and npm (playwright-core from the npm registry, for the browser test):
# Debian's packages unless a Node.js with npm is already installed (a Node.js
# from elsewhere bundles npm, and Debian's npm would conflict with it).
if ! command -v npm >/dev/null 2>&1; then
  packages+=(nodejs npm)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages already installed"
else
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  echo "install-deps: installing ${missing[*]}"
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# playwright-core for the report's browser test, at the version package-lock.json
# pins (tools/browser-test); it drives Debian's chromium and downloads no browser.
cd "$(dirname "$0")/../tools/browser-test"
if [ ! -d node_modules/playwright-core ]; then
  PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error
fi
