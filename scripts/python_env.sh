# Sourced by setup.sh, test.sh and demo.sh: PYTHON, the interpreter sprintblur is installed into.
#   $PYTHON when set; else python3 when it already runs inside a virtual environment; else the
#   checkout's own .venv (created here, with the base interpreter's packages visible, so that a
#   system interpreter that refuses installs (PEP 668, Debian's python3) is never installed into).
if [[ -z ${PYTHON:-} ]]; then
  if python3 -c 'import sys; sys.exit(0 if sys.prefix != sys.base_prefix else 1)' 2>/dev/null; then
    PYTHON=$(command -v python3)
  else
    if [[ ! -x .venv/bin/python ]]; then
      if ! python3 -c 'import ensurepip, venv' 2>/dev/null; then
        echo "setup: installing python3-venv (python3 has no venv module)"
        SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
        $SUDO apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends python3-venv >/dev/null
      fi
      echo "setup: creating the virtual environment .venv"
      python3 -m venv --system-site-packages .venv
    fi
    PYTHON=$PWD/.venv/bin/python
  fi
fi
export PYTHON
# The environment's scripts (sprintblur, cmake installed by pip) first on the PATH.
PATH="$(dirname "$PYTHON"):$PATH"
export PATH
